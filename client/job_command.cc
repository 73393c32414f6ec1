#include "client/job_command.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>
#include <grpcpp/grpcpp.h>
#include <nlohmann/json.hpp>

#include "core/models/method_registry.h"
#include "core/util/files.h"
#include "core/util/json_fields.h"
#include "noctua/v1/jobs.grpc.pb.h"
#include "proto/convert/status_convert.h"
#include "rpc/tls.h"
#include "rpc/token.h"

namespace noctua {
namespace {

struct ConnectionFlags {
  std::string coordinator = "127.0.0.1:50051";
  std::string token_file;
  TlsFlags tls;
  double timeout_s = 30;
};

struct SubmitFlags {
  std::string spec_file;
  std::string name, model = "joint", data, checkpoint_dir, model_options;
  int64_t samples = 0;
  int min_workers = 1, max_workers = 0, micro_batch = 0, checkpoint_every = 0, stages = 0;
  double heartbeat_timeout = 0, rendezvous_grace = 0, collective_timeout = 0, max_wait = 0;
  bool watch = false;
};

struct JobFlags {
  ConnectionFlags conn;
  SubmitFlags submit;
  std::string job_id;
  bool json = false;
  bool all = false;
  std::string reason;
};

class JobsClient {
 public:
  static StatusOr<JobsClient> Connect(const ConnectionFlags& f) {
    NOCTUA_ASSIGN_OR_RETURN(std::string token, LoadToken(f.token_file));
    NOCTUA_ASSIGN_OR_RETURN(std::shared_ptr<grpc::Channel> channel, MakeChannel(f.coordinator, f.tls));
    return JobsClient(v1::Jobs::NewStub(channel), std::move(token), f);
  }

  template <typename Req, typename Resp>
  Status Call(grpc::Status (v1::Jobs::Stub::*method)(grpc::ClientContext*, const Req&, Resp*),
              const Req& req, Resp* resp) {
    grpc::ClientContext ctx;
    Prepare(&ctx, true);
    return Annotate(FromGrpcStatus((stub_.get()->*method)(&ctx, req, resp)));
  }
  std::unique_ptr<grpc::ClientReader<v1::JobEvent>> Watch(grpc::ClientContext* ctx,
                                                          const std::string& job_id) {
    Prepare(ctx, false);
    v1::WatchJobRequest req;
    req.set_job_id(job_id);
    return stub_->WatchJob(ctx, req);
  }
  Status Annotate(const Status& s) const {
    return s.code() == StatusCode::kUnavailable ? s.WithContext("--coordinator " + flags_.coordinator)
                                                : s;
  }

 private:
  JobsClient(std::unique_ptr<v1::Jobs::Stub> stub, std::string token, ConnectionFlags f)
      : stub_(std::move(stub)), token_(std::move(token)), flags_(std::move(f)) {}
  void Prepare(grpc::ClientContext* ctx, bool deadline) {
    AddToken(ctx, token_);
    if (deadline) {
      ctx->set_deadline(std::chrono::system_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(flags_.timeout_s * 1e3)));
    }
  }

  std::unique_ptr<v1::Jobs::Stub> stub_;
  std::string token_;
  ConnectionFlags flags_;
};

std::string StateName(v1::JobState s) {
  std::string n = v1::JobState_Name(s);
  return n.rfind("JOB_", 0) == 0 ? n.substr(4) : n;
}

bool Terminal(v1::JobState s) {
  return s == v1::JOB_SUCCEEDED || s == v1::JOB_FAILED || s == v1::JOB_CANCELLED;
}

std::string Duration(double seconds) {
  if (seconds < 0) return "?";
  const int64_t s = static_cast<int64_t>(std::llround(seconds));
  return s >= 3600 ? fmt::format("{}:{:02d}:{:02d}", s / 3600, (s / 60) % 60, s % 60)
                   : fmt::format("{}:{:02d}", s / 60, s % 60);
}

std::string Losses(const v1::JobStatus& st) {
  std::string out;
  for (const auto& [k, v] : st.losses()) out += fmt::format("{}{} {:.4g}", out.empty() ? "" : " ", k, v);
  return out;
}

// "[#########-----------]  45%  epoch 2/3  step 120/256  mse 0.0123  412 pairs/s  ETA 0:32
//  round 2 (3 workers)"
std::string ProgressLine(const v1::JobStatus& st) {
  const double frac = st.total_steps() > 0
                          ? static_cast<double>(st.global_step()) / static_cast<double>(st.total_steps())
                          : 0;
  constexpr int kWidth = 24;
  const int filled = static_cast<int>(std::floor(frac * kWidth));
  std::string bar = "[" + std::string(filled, '#') + std::string(kWidth - filled, '-') + "]";
  const int64_t epochs = st.steps_per_epoch() > 0 ? st.total_steps() / st.steps_per_epoch() : 0;
  std::string line = fmt::format("{} {:3.0f}%  epoch {}/{}  step {}/{}", bar, 100 * frac,
                                 std::min(st.epoch() + 1, std::max<int64_t>(epochs, 1)), epochs,
                                 st.global_step(), st.total_steps());
  if (st.spec().num_stages() > 1) {
    line += fmt::format("  stage {}/{}", st.stage() + 1, st.spec().num_stages());
  }
  if (!st.losses().empty()) line += "  " + Losses(st);
  if (st.pairs_per_second() > 0) line += fmt::format("  {:.0f} pairs/s", st.pairs_per_second());
  if (!Terminal(st.state())) line += "  ETA " + Duration(st.eta_seconds());
  if (st.world_size() > 0) {
    line += fmt::format("  round {} ({} worker{})", st.round(), st.world_size(),
                        st.world_size() == 1 ? "" : "s");
  } else {
    line += "  " + StateName(st.state());
  }
  return line;
}

void PrintStatus(const v1::JobStatus& st) {
  std::printf("job %s  %s%s%s\n", st.job_id().c_str(), StateName(st.state()).c_str(),
              st.message().empty() ? "" : ": ", st.message().c_str());
  std::printf("  name            %s\n", st.spec().name().c_str());
  std::printf("  model           %s (%lld pairs)\n", st.spec().model().c_str(),
              static_cast<long long>(st.spec().num_samples()));
  std::printf("  progress        %s\n", ProgressLine(st).c_str());
  std::printf("  workers         %d..%d; round %lld; %lld rounds started; %d waiting\n",
              st.spec().min_workers(), st.spec().max_workers(), static_cast<long long>(st.round()),
              static_cast<long long>(st.rounds_started()), st.waiting_workers());
  for (const v1::Member& m : st.members()) {
    std::printf("    rank %-3d %s (%s) at %s\n", m.rank(), m.name().c_str(), m.worker_id().c_str(),
                m.host().c_str());
  }
  if (!st.last_checkpoint().path().empty()) {
    std::printf("  checkpoint      step %lld, epoch %lld: %s\n",
                static_cast<long long>(st.last_checkpoint().global_step()),
                static_cast<long long>(st.last_checkpoint().epoch()),
                st.last_checkpoint().path().c_str());
  }
  for (const v1::RejectedCheckpoint& r : st.rejected_checkpoints()) {
    std::printf("  set aside       step %lld: %s (%s could not load it: %s)\n",
                static_cast<long long>(r.checkpoint().global_step()),
                r.checkpoint().path().c_str(), r.reported_by().c_str(), r.reason().c_str());
  }
}

int Fail(const char* what, const Status& s) { return ReportFatal(what, s); }

// A learned method's job runs all its stages (transnet-after-featnet: FeatNet, then TransNet
// in front of it) unless its model options start it at a given stage; anything else has one.
StatusOr<int> DefaultStages(const v1::JobSpec& spec) {
  StatusOr<Method> method = ParseMethod(spec.model());
  if (!method.ok()) return 1;  // toy-regression, or a model the workers know and we do not
  const MethodInfo& info = GetMethodInfo(*method);
  if (info.num_stages <= 1 || spec.model_options().empty()) return std::max(1, info.num_stages);
  const nlohmann::json options = nlohmann::json::parse(spec.model_options(), nullptr,
                                                       /*allow_exceptions=*/false);
  if (!options.is_object()) {
    return InvalidArgumentError("--model-options: not a JSON object");
  }
  for (const char* key : {"stage", "init_checkpoint", "pretrained_featnet"}) {
    if (options.contains(key)) return 1;  // one stage, started where the options say
  }
  return info.num_stages;
}

StatusOr<v1::JobSpec> BuildSpec(const CommonFlags& common, const NoctuaConfig& config,
                                const SubmitFlags& f, const CLI::App* cmd) {
  v1::JobSpec spec;
  if (!f.spec_file.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(f.spec_file));
    google::protobuf::util::JsonParseOptions opts;
    const auto st = google::protobuf::util::JsonStringToMessage(text, &spec, opts);
    if (!st.ok()) {
      return InvalidArgumentError(fmt::format("--spec {}: {}", f.spec_file, st.message().as_string()));
    }
  }
  auto given = [cmd](const char* flag) { return cmd->count(flag) > 0; };
  if (given("--name")) spec.set_name(f.name);
  if (given("--model") || spec.model().empty()) spec.set_model(f.model);
  if (given("--data")) spec.set_data_path(f.data);
  if (given("--samples")) spec.set_num_samples(f.samples);
  if (given("--checkpoint-dir")) spec.set_checkpoint_dir(f.checkpoint_dir);
  if (given("--model-options")) spec.set_model_options(f.model_options);
  if (given("--min-workers") || spec.min_workers() == 0) spec.set_min_workers(f.min_workers);
  if (given("--max-workers")) spec.set_max_workers(f.max_workers);
  if (given("--micro-batch")) spec.set_micro_batch_size(f.micro_batch);
  if (given("--checkpoint-every")) spec.set_checkpoint_every_steps(f.checkpoint_every);
  if (given("--heartbeat-timeout")) spec.set_heartbeat_timeout_s(f.heartbeat_timeout);
  if (given("--rendezvous-grace")) spec.set_rendezvous_grace_s(f.rendezvous_grace);
  if (given("--collective-timeout")) spec.set_collective_timeout_s(f.collective_timeout);
  if (given("--max-wait")) spec.set_max_wait_s(f.max_wait);
  if (given("--stages")) {
    spec.set_num_stages(f.stages);
  } else if (spec.num_stages() == 0) {
    NOCTUA_ASSIGN_OR_RETURN(const int stages, DefaultStages(spec));
    spec.set_num_stages(stages);
  }
  // The job's config: the effective tree of --config/--set, unless the spec file has one and
  // neither flag was given.
  if (spec.config_json().empty() || !common.config_path.empty() || !common.overrides.empty()) {
    spec.set_config_json(WriteJsonFields(config));
  }
  // Relative checkpoint directories mean the caller's working directory.
  if (!spec.checkpoint_dir().empty() && spec.checkpoint_dir()[0] != '/') {
    char cwd[4096];
    if (::getcwd(cwd, sizeof(cwd))) spec.set_checkpoint_dir(std::string(cwd) + "/" + spec.checkpoint_dir());
  }
  return spec;
}

int Watch(JobsClient* client, const std::string& job_id) {
  const bool tty = ::isatty(STDERR_FILENO) != 0;
  grpc::ClientContext ctx;
  auto reader = client->Watch(&ctx, job_id);
  v1::JobEvent event;
  v1::JobStatus last;
  auto last_print = std::chrono::steady_clock::now() - std::chrono::hours(1);
  bool line_open = false;
  while (reader->Read(&event)) {
    last = event.status();
    const auto now = std::chrono::steady_clock::now();
    if (!event.text().empty()) {
      if (line_open) std::fputs("\n", stderr);
      std::fprintf(stderr, "%s\n", event.text().c_str());
      line_open = false;
    }
    const bool due = tty ? now - last_print > std::chrono::milliseconds(100)
                         : now - last_print > std::chrono::seconds(5);
    if (due || Terminal(last.state()) || event.kind() == v1::JobEvent::SNAPSHOT) {
      if (tty) {
        std::fprintf(stderr, "\r\033[K%s", ProgressLine(last).c_str());
        line_open = true;
      } else {
        std::fprintf(stderr, "%s\n", ProgressLine(last).c_str());
      }
      last_print = now;
    }
    if (Terminal(last.state())) break;
  }
  if (line_open) std::fputs("\n", stderr);
  const grpc::Status s = reader->Finish();
  if (!Terminal(last.state())) {
    return Fail("noctua job watch", client->Annotate(s.ok() ? UnavailableError("the watch ended early")
                                                            : FromGrpcStatus(s)));
  }
  std::printf("%s %s%s%s\n", last.job_id().c_str(), StateName(last.state()).c_str(),
              last.message().empty() ? "" : ": ", last.message().c_str());
  return last.state() == v1::JOB_SUCCEEDED ? 0 : 1;
}

int RunSubmit(const CommonFlags& common, JobFlags* f, const CLI::App* cmd) {
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "noctua");
  if (!config.ok()) return Fail("noctua job submit", config.status());
  StatusOr<v1::JobSpec> spec = BuildSpec(common, *config, f->submit, cmd);
  if (!spec.ok()) return Fail("noctua job submit", spec.status());
  StatusOr<JobsClient> client = JobsClient::Connect(f->conn);
  if (!client.ok()) return Fail("noctua job submit", client.status());
  v1::SubmitJobRequest req;
  *req.mutable_spec() = *spec;
  v1::SubmitJobResponse resp;
  if (Status s = client->Call(&v1::Jobs::Stub::SubmitJob, req, &resp); !s.ok()) {
    return Fail("noctua job submit", s);
  }
  std::printf("%s\n", resp.job_id().c_str());
  std::fflush(stdout);
  return f->submit.watch ? Watch(&*client, resp.job_id()) : 0;
}

void AddConnectionFlags(CLI::App* cmd, ConnectionFlags* f) {
  cmd->add_option("--coordinator", f->coordinator, "Coordinator address (host:port)")
      ->capture_default_str();
  cmd->add_option("--token-file", f->token_file,
                  "File holding the coordinator's jobs token (default: $NOCTUA_TOKEN)");
  AddClientTlsFlags(cmd, &f->tls, "coordinator");
  cmd->add_option("--timeout", f->timeout_s, "Seconds to wait for each answer")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
}

}  // namespace

void AddJobCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  auto f = std::make_shared<JobFlags>();
  CLI::App* job = app->add_subcommand("job", "Submit and follow cluster training jobs");
  job->require_subcommand(1);
  job->fallthrough();
  AddConnectionFlags(job, &f->conn);

  CLI::App* submit = job->add_subcommand(
      "submit", "Submit a job (config: the global --config/--set); prints its id");
  SubmitFlags& sf = f->submit;
  submit->add_option("--spec", sf.spec_file, "JobSpec as JSON (proto field names); flags override it");
  submit->add_option("--name", sf.name, "Label for listings");
  submit->add_option("--model", sf.model,
                     "Worker model: a learned method (joint, featnet, ...) or toy-regression")->capture_default_str();
  submit->add_option("--model-options", sf.model_options, "Model options as a JSON object");
  submit->add_option("--stages", sf.stages,
                     "Stages the job runs one after another (0: the method's own count, or 1 "
                     "when --model-options names a stage, init_checkpoint or "
                     "pretrained_featnet)");
  submit->add_option("--data", sf.data, "Dataset path on storage every worker reads");
  submit->add_option("--samples", sf.samples, "Training pairs in the dataset (ids 0..N-1)");
  submit->add_option("--checkpoint-dir", sf.checkpoint_dir,
                     "Shared directory for checkpoints (relative: to the current directory)");
  submit->add_option("--min-workers", sf.min_workers, "Fewest workers a round starts with")
      ->capture_default_str();
  submit->add_option("--max-workers", sf.max_workers, "Most workers a round takes (0: min)")
      ->capture_default_str();
  submit->add_option("--micro-batch", sf.micro_batch,
                     "Pairs per forward/backward on a worker (0: its whole share)")
      ->capture_default_str();
  submit->add_option("--checkpoint-every", sf.checkpoint_every,
                     "Commit a checkpoint every N steps (0: epoch ends only)")
      ->capture_default_str();
  submit->add_option("--heartbeat-timeout", sf.heartbeat_timeout, "Seconds before a silent worker is dead (0: 10)");
  submit->add_option("--rendezvous-grace", sf.rendezvous_grace, "Seconds to wait for more than min workers (0: 2)");
  submit->add_option("--collective-timeout", sf.collective_timeout, "Seconds a collective may take (0: 60)");
  submit->add_option("--max-wait", sf.max_wait, "Fail after this long without min workers (0: never)");
  submit->add_flag("--watch", sf.watch, "Follow the job until it ends (exit 0 on success)");
  submit->callback([common, f, run, submit] {
    *run = [common, f, submit] { return RunSubmit(*common, f.get(), submit); };
  });

  CLI::App* status = job->add_subcommand("status", "Show one job");
  status->add_option("job", f->job_id, "Job id")->required();
  status->add_flag("--json", f->json, "Print the JobStatus message as JSON");
  status->callback([common, f, run] {
    *run = [common, f] {
      StatusOr<NoctuaConfig> logging = SetUpProcess(*common, "noctua");
      if (!logging.ok()) return Fail("noctua job status", logging.status());
      StatusOr<JobsClient> client = JobsClient::Connect(f->conn);
      if (!client.ok()) return Fail("noctua job status", client.status());
      v1::GetJobRequest req;
      req.set_job_id(f->job_id);
      v1::JobStatus st;
      if (Status s = client->Call(&v1::Jobs::Stub::GetJob, req, &st); !s.ok()) {
        return Fail("noctua job status", s);
      }
      if (f->json) {
        std::string out;
        google::protobuf::util::JsonPrintOptions opts;
        opts.add_whitespace = true;
        opts.preserve_proto_field_names = true;
        (void)google::protobuf::util::MessageToJsonString(st, &out, opts);
        std::fputs(out.c_str(), stdout);
      } else {
        PrintStatus(st);
      }
      return 0;
    };
  });

  CLI::App* list = job->add_subcommand("list", "List jobs");
  list->add_flag("--all", f->all, "Include finished jobs");
  list->callback([common, f, run] {
    *run = [common, f] {
      StatusOr<NoctuaConfig> logging = SetUpProcess(*common, "noctua");
      if (!logging.ok()) return Fail("noctua job list", logging.status());
      StatusOr<JobsClient> client = JobsClient::Connect(f->conn);
      if (!client.ok()) return Fail("noctua job list", client.status());
      v1::ListJobsRequest req;
      req.set_include_finished(f->all);
      v1::ListJobsResponse resp;
      if (Status s = client->Call(&v1::Jobs::Stub::ListJobs, req, &resp); !s.ok()) {
        return Fail("noctua job list", s);
      }
      std::printf("%-11s %-10s %-16s %-16s %13s %7s  %s\n", "JOB", "STATE", "NAME", "MODEL", "STEP",
                  "WORKERS", "LOSSES");
      for (const v1::JobStatus& st : resp.jobs()) {
        std::printf("%-11s %-10s %-16.16s %-16.16s %6lld/%-6lld %7d  %s\n", st.job_id().c_str(),
                    StateName(st.state()).c_str(), st.spec().name().c_str(), st.spec().model().c_str(),
                    static_cast<long long>(st.global_step()), static_cast<long long>(st.total_steps()),
                    st.world_size(), Losses(st).c_str());
      }
      return 0;
    };
  });

  CLI::App* watch = job->add_subcommand("watch", "Follow a job with a live progress line");
  watch->add_option("job", f->job_id, "Job id")->required();
  watch->callback([common, f, run] {
    *run = [common, f] {
      StatusOr<NoctuaConfig> logging = SetUpProcess(*common, "noctua");
      if (!logging.ok()) return Fail("noctua job watch", logging.status());
      StatusOr<JobsClient> client = JobsClient::Connect(f->conn);
      if (!client.ok()) return Fail("noctua job watch", client.status());
      return Watch(&*client, f->job_id);
    };
  });

  CLI::App* cancel = job->add_subcommand("cancel", "Cancel a job");
  cancel->add_option("job", f->job_id, "Job id")->required();
  cancel->add_option("--reason", f->reason, "Why (recorded with the job)");
  cancel->callback([common, f, run] {
    *run = [common, f] {
      StatusOr<NoctuaConfig> logging = SetUpProcess(*common, "noctua");
      if (!logging.ok()) return Fail("noctua job cancel", logging.status());
      StatusOr<JobsClient> client = JobsClient::Connect(f->conn);
      if (!client.ok()) return Fail("noctua job cancel", client.status());
      v1::CancelJobRequest req;
      req.set_job_id(f->job_id);
      req.set_reason(f->reason);
      v1::JobStatus st;
      if (Status s = client->Call(&v1::Jobs::Stub::CancelJob, req, &st); !s.ok()) {
        return Fail("noctua job cancel", s);
      }
      std::printf("%s %s\n", st.job_id().c_str(), StateName(st.state()).c_str());
      return 0;
    };
  });
}

}  // namespace noctua
