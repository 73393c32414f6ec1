#include "worker/worker.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <cstdlib>
#include <functional>
#include <mutex>
#include <optional>
#include <thread>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/util/files.h"
#include "rpc/file_crc.h"
#include "worker/training_seams.h"
#include "worker/rpc_store.h"

namespace noctua {

// Sends rank 0's progress reports off the training thread: the latest report replaces an
// unsent one, so a slow coordinator never slows a step.
class ProgressReporter {
 public:
  explicit ProgressReporter(CoordinatorClient* client) : client_(client) {
    thread_ = std::thread([this] { Loop(); });
  }
  ~ProgressReporter() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  void Post(v1::ProgressReport report) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      pending_ = std::move(report);
    }
    cv_.notify_all();
  }

 private:
  void Loop() {
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      cv_.wait(lock, [&] { return stop_ || pending_.has_value(); });
      if (stop_) return;
      v1::ProgressReport r = std::move(*pending_);
      pending_.reset();
      lock.unlock();
      StatusOr<v1::ProgressAck> ack = client_->ReportProgress(r);
      if (!ack.ok()) spdlog::debug("progress report: {}", ack.status().ToString());
      lock.lock();
    }
  }

  CoordinatorClient* client_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::optional<v1::ProgressReport> pending_;
  bool stop_ = false;
  std::thread thread_;
};

namespace {

using Ms = std::chrono::milliseconds;

// Where a round stands in the job's stages (spec.num_stages, each train.epochs epochs).
struct StageSpan {
  int num_stages = 1;
  int stage = 0;            // the stage the round trains
  int64_t stage_steps = 0;  // steps of one stage
  int64_t first_step = 0;   // the stage's first global step
};

StageSpan SpanOf(const v1::JoinResponse& a, const NoctuaConfig& config) {
  StageSpan s;
  s.num_stages = std::max(1, a.spec().num_stages());
  s.stage_steps = std::max<int64_t>(1, config.train.epochs * a.steps_per_epoch());
  const int64_t done = a.restore().path().empty() ? 0 : a.restore().global_step();
  s.stage = static_cast<int>(std::min<int64_t>(done / s.stage_steps, s.num_stages - 1));
  s.first_step = s.stage * s.stage_steps;
  return s;
}

Ms MsOf(double seconds) {
  return std::chrono::duration_cast<Ms>(std::chrono::duration<double>(seconds));
}

std::string DefaultName() {
  char host[256] = {0};
  ::gethostname(host, sizeof(host) - 1);
  return fmt::format("{}:{}", host, ::getpid());
}

v1::WorkerScope ScopeOf(const std::string& job, const std::string& worker, const std::string& key,
                        int64_t round) {
  v1::WorkerScope s;
  s.set_job_id(job);
  s.set_worker_id(worker);
  s.set_member_key(key);
  s.set_round(round);
  return s;
}

}  // namespace

Worker::Worker(WorkerOptions options, std::shared_ptr<grpc::Channel> channel,
               const ModelRegistry* registry)
    : options_(std::move(options)),
      registry_(registry),
      client_(std::move(channel), options_.token, options_.coordinator_timeout_s),
      heartbeat_(&client_, options_.coordinator_timeout_s),
      reporter_(std::make_unique<ProgressReporter>(&client_)) {
  if (options_.name.empty()) options_.name = DefaultName();
  if (!options_.sample_log.empty()) {
    sample_log_ = std::fopen(options_.sample_log.c_str(), "a");
    if (!sample_log_) spdlog::error("--sample-log {}: cannot open", options_.sample_log);
  }
}

Worker::~Worker() {
  heartbeat_.Stop();
  reporter_.reset();
  reaper_.Join();
  if (sample_log_) std::fclose(sample_log_);
}

bool Worker::Abandon() const {
  return heartbeat_.round_stale() || heartbeat_.job_terminal() || heartbeat_.coordinator_lost();
}

void Worker::LeaveQuietly(const v1::WorkerScope& scope, const std::string& reason, bool unrunnable) {
  if (worker_id_.empty()) return;
  v1::LeaveRequest req;
  *req.mutable_scope() = scope;
  req.set_reason(reason);
  req.set_job_unrunnable(unrunnable);
  if (Status s = client_.Leave(req); !s.ok()) spdlog::debug("leave: {}", s.ToString());
}

Status Worker::Run() {
  int64_t failed_round = 0, unloadable_restore_step = 0;
  std::string reason;
  while (!stop_) {
    StatusOr<v1::JoinResponse> joined =
        JoinUntilAssigned(failed_round, reason, unloadable_restore_step);
    if (!joined.ok()) {
      if (stop_) break;
      return joined.status();
    }
    failed_round = unloadable_restore_step = 0;
    reason.clear();
    switch (joined->outcome()) {
      case v1::JoinResponse::NO_JOB:
        if (options_.keep_serving) {
          std::this_thread::sleep_for(Ms(1000));
          continue;
        }
        spdlog::info("no job needs workers");
        return Status::Ok();
      case v1::JoinResponse::JOB_FINISHED:
        spdlog::info("job {} is {}", joined->job_id(), v1::JobState_Name(joined->job_state()));
        if (options_.keep_serving && options_.job_id.empty()) {
          job_id_.clear();
          continue;
        }
        return Status::Ok();
      case v1::JoinResponse::ASSIGNED:
        break;
      default:
        return InternalError("Join: unexpected outcome");
    }
    const v1::WorkerScope scope =
        ScopeOf(joined->job_id(), worker_id_, member_key_, joined->round());
    RoundResult r = RunRound(*joined);
    switch (r.kind) {
      case RoundResult::kDone:
        spdlog::info("job {} finished", joined->job_id());
        LeaveQuietly(scope, "job finished", false);
        model_.reset();
        if (options_.keep_serving && options_.job_id.empty()) {
          job_id_.clear();
          continue;
        }
        return Status::Ok();
      case RoundResult::kStageDone:
        spdlog::info("job {}: a stage ended with round {}; joining the next stage's round",
                     joined->job_id(), joined->round());
        continue;
      case RoundResult::kFailed:
        spdlog::warn("round {} abandoned: {}", joined->round(), r.why);
        failed_round = joined->round();
        reason = r.why;
        continue;
      case RoundResult::kBadRestore:
        spdlog::error("round {}: {}; telling the coordinator", joined->round(), r.why);
        failed_round = joined->round();
        unloadable_restore_step = joined->restore().global_step();
        reason = r.why;
        continue;
      case RoundResult::kStopped:
        LeaveQuietly(scope, "stop requested", false);
        return Status::Ok();
      case RoundResult::kUnrunnable:
        LeaveQuietly(scope, r.status.ToString(), true);
        return r.status;
      case RoundResult::kFatal:
        LeaveQuietly(scope, r.status.ToString(), false);
        return r.status;
    }
  }
  LeaveQuietly(ScopeOf(job_id_, worker_id_, member_key_, 0), "stop requested", false);
  return Status::Ok();
}

StatusOr<v1::JoinResponse> Worker::JoinUntilAssigned(int64_t failed_round,
                                                      const std::string& reason,
                                                      int64_t unloadable_restore_step) {
  v1::JoinRequest req;
  req.set_worker_id(worker_id_);
  req.set_member_key(member_key_);
  req.set_name(options_.name);
  req.set_job_id(!options_.job_id.empty() ? options_.job_id : job_id_);
  req.set_host(options_.host);
  req.set_device(options_.device);
  req.set_failed_round(failed_round);
  req.set_reason(reason);
  req.set_unloadable_restore_step(unloadable_restore_step);
  req.set_wait_ms(2000);
  while (true) {
    if (stop_) return CancelledError("stop requested");
    NOCTUA_ASSIGN_OR_RETURN(v1::JoinResponse resp,
                            client_.Join(req, [this] { return stop_.load(); }));
    worker_id_ = resp.worker_id();
    member_key_ = resp.member_key();
    req.set_worker_id(worker_id_);
    req.set_member_key(member_key_);
    req.set_failed_round(0);
    req.set_unloadable_restore_step(0);
    req.clear_reason();
    if (!resp.job_id().empty()) {
      job_id_ = resp.job_id();
      req.set_job_id(job_id_);
    }
    if (resp.outcome() != v1::JoinResponse::WAIT) return resp;
  }
}

Status Worker::PrepareModel(const v1::JoinResponse& a, const NoctuaConfig& config,
                            RoundResult::Kind* failure) {
  ModelContext ctx;
  ctx.model = a.spec().model();
  ctx.model_options = a.spec().model_options();
  ctx.config = &config;
  ctx.data_path = a.spec().data_path();
  ctx.device = options_.device;
  ctx.seed = config.train.seed;
  ctx.rank = a.rank();
  ctx.world_size = a.world_size();
  const v1::CheckpointRef& restore = a.restore();
  // The stage this round trains: the one its restore point is in (a stage's last checkpoint
  // begins the next stage; the coordinator ends every round there).
  const StageSpan span = SpanOf(a, config);
  ctx.num_stages = span.num_stages;
  ctx.stage = span.stage;
  ctx.stage_first_epoch = span.stage * config.train.epochs;
  const bool stage_start = span.stage > 0 && restore.global_step() == span.first_step;
  if (span.stage > 0) ctx.stage_init_checkpoint = restore.path();
  // A fresh model every round, also before loading a checkpoint: what a previous round left
  // (e.g. optimiser state for parameters the checkpoint has none for) must not survive.
  model_.reset();
  if (!restore.path().empty()) {
    // A file this worker cannot read at all (missing, no permission) is its own problem: it
    // cannot take part. A file it reads but finds damaged is the checkpoint's: the
    // coordinator sets it aside and restores an older one. Checked before the factory,
    // which reads a later stage's starting point.
    *failure = RoundResult::kFatal;
    StatusOr<uint32_t> crc = FileCrc32(restore.path());
    if (!crc.ok()) return crc.status().WithContext("restore checkpoint");
    *failure = RoundResult::kBadRestore;
    if (*crc != restore.crc32()) {
      return DataLossError(fmt::format("restore checkpoint {}: crc32 {:08x}, committed as {:08x}",
                                       restore.path(), *crc, restore.crc32()));
    }
  }
  StatusOr<std::unique_ptr<DataParallelModel>> m = registry_->Create(ctx);
  if (!m.ok()) {
    // A later stage's factory read the restore checkpoint: damage there is the checkpoint's.
    *failure = span.stage > 0 && m.status().code() == StatusCode::kDataLoss
                   ? RoundResult::kBadRestore
                   : RoundResult::kUnrunnable;
    return m.status();
  }
  model_ = std::move(*m);
  // A new stage's model took its networks from the checkpoint and starts a fresh optimiser.
  if (restore.path().empty() || stage_start) return Status::Ok();
  int64_t epoch = 0, step = 0;
  if (Status s = model_->Load(restore.path(), &epoch, &step); !s.ok()) {
    model_.reset();
    // DATA_LOSS: truncated or failing its own checksums. Anything else (a file of another
    // format version, tensors this model does not have) is no damage but a mismatch between
    // this worker and the job, which an older checkpoint would not cure.
    if (s.code() != StatusCode::kDataLoss) *failure = RoundResult::kFatal;
    return s.WithContext("restore checkpoint " + restore.path());
  }
  if (step != restore.global_step() || epoch != restore.epoch()) {
    model_.reset();
    return DataLossError(fmt::format("{} holds epoch {} step {}, committed as epoch {} step {}",
                                     restore.path(), epoch, step, restore.epoch(),
                                     restore.global_step()));
  }
  return Status::Ok();
}

Worker::RoundResult Worker::RunRound(const v1::JoinResponse& a) {
  const v1::WorkerScope scope = ScopeOf(a.job_id(), worker_id_, member_key_, a.round());
  heartbeat_.SetScope(scope, a.heartbeat_interval_s());
  spdlog::info("job {} round {}: rank {} of {}, from {}", a.job_id(), a.round(), a.rank(),
               a.world_size(),
               a.restore().path().empty() ? std::string("the initial state")
                                          : fmt::format("step {}", a.restore().global_step()));
  RoundResult result{RoundResult::kFailed, "", Status::Ok()};
  StatusOr<NoctuaConfig> config = ParseConfig(
      a.spec().config_json().empty() ? std::string("{}") : a.spec().config_json(), "spec.config_json");
  if (!config.ok()) return {RoundResult::kUnrunnable, config.status().message(), config.status()};
  RoundResult::Kind failure = RoundResult::kFatal;
  if (Status s = PrepareModel(a, *config, &failure); !s.ok()) return {failure, s.message(), s};

  const bool cuda = options_.device.rfind("cuda", 0) == 0;
  CommGroupOptions group_options;
  group_options.backend = cuda ? "nccl" : "gloo";
  group_options.host = options_.host;
  group_options.timeout = MsOf(a.spec().collective_timeout_s());
  auto store = c10::make_intrusive<RpcStore>(&client_, scope, group_options.timeout,
                                             [this] { return Abandon(); });
  StatusOr<std::unique_ptr<CommGroup>> group =
      CreateCommGroup(store, a.rank(), a.world_size(), group_options);
  if (!group.ok()) {
    result.why = Abandon() ? heartbeat_.AbandonReason() : group.status().message();
    result.status = group.status();
  } else {
    result = Train(a, scope, *config, group->get());
    reaper_.Discard(std::move(*group));
  }
  heartbeat_.SetScope(ScopeOf(a.job_id(), worker_id_, member_key_, 0), a.heartbeat_interval_s());
  return result;
}

namespace {

// Rank 0 saves and commits; the other ranks' sink does nothing.
class CommitSink final : public CheckpointSink {
 public:
  using SaveFn = std::function<StatusOr<bool>(const CheckpointPoint&, bool)>;
  explicit CommitSink(SaveFn save) : save_(std::move(save)) {}
  StatusOr<bool> Save(DataParallelModel&, const CheckpointPoint& at, bool final) override {
    return save_ ? save_(at, final) : false;
  }

 private:
  SaveFn save_;
};

}  // namespace

Worker::RoundResult Worker::Train(const v1::JoinResponse& a, const v1::WorkerScope& scope,
                                  const NoctuaConfig& config, CommGroup* group) {
  using End = TrainingLoopResult::End;
  const Ms timeout = MsOf(a.spec().collective_timeout_s());
  const auto abandon = [this] { return Abandon(); };
  const std::vector<at::Tensor> params = model_->parameters();
  const at::Device device = params.empty() ? at::Device(at::kCPU) : params.front().device();

  const int64_t spe = a.steps_per_epoch();
  const StageSpan span = SpanOf(a, config);
  const int64_t total = span.num_stages * span.stage_steps;  // the job's last step
  const int64_t stage_end = span.first_step + span.stage_steps;
  const bool fresh = a.restore().path().empty();
  TrainingLoopOptions lo;
  lo.epochs = (span.stage + 1) * config.train.epochs;  // the round ends with its stage
  lo.steps_per_epoch = spe;
  lo.start_epoch = fresh ? 0 : a.restore().epoch();
  lo.start_global_step = fresh ? 0 : a.restore().global_step();
  lo.checkpoint_every = a.spec().checkpoint_every_steps();
  lo.interrupted = [this] { return stop_.load() || Abandon(); };
  lo.on_micro_batch = [&](int64_t epoch, const PlannedStep& step, int64_t global_step, int micro) {
    LogMicroBatch(a, epoch, step.step_in_epoch, global_step, micro, step.global_count,
                  step.micro_batches[static_cast<size_t>(micro)]);
  };
  lo.on_step = [&](const StepRecord& r) -> Status {
    heartbeat_.SetStep(r.global_step);
    if (a.rank() != 0) return Status::Ok();
    v1::ProgressReport report;
    *report.mutable_scope() = scope;
    report.set_epoch(r.epoch);
    report.set_step_in_epoch(r.step_in_epoch);
    report.set_global_step(r.global_step);
    for (const auto& [name, value] : r.values) (*report.mutable_losses())[name] = value;
    report.set_pairs(r.pairs);
    report.set_step_seconds(r.step_seconds);
    reporter_->Post(std::move(report));
    return Status::Ok();
  };

  AssignmentStepPlan plan(&client_, scope, a.spec().micro_batch_size(), abandon);
  GroupCollective collective(group, device, static_cast<int64_t>(options_.bucket_mb * (1 << 20)),
                             options_.overlap, abandon, timeout);
  CommitSink::SaveFn commit;
  if (a.rank() == 0) {
    commit = [&, total](const CheckpointPoint& at, bool loop_final) -> StatusOr<bool> {
      // The loop's last step is the job's only in its last stage.
      const bool final = loop_final && at.global_step == total;
      StatusOr<bool> round_ended =
          SaveAndCommit(a, scope, at.epoch, at.step_in_epoch, at.global_step, final);
      if (!round_ended.ok() && final) {
        // The commit may have landed and only its answer got lost (a retry then finds the
        // job already finished): ask.
        v1::HeartbeatRequest hb;
        *hb.mutable_scope() = scope;
        StatusOr<v1::HeartbeatResponse> r = client_.Heartbeat(hb, Ms(5000));
        if (r.ok() && r->job_state() == v1::JOB_SUCCEEDED) return false;
      }
      return round_ended;
    };
  }
  CommitSink sink(std::move(commit));
  const TrainingLoopResult r = RunTrainingLoop(*model_, plan, collective, sink, lo);

  switch (r.end) {
    case End::kInterrupted:
      if (stop_) return {RoundResult::kStopped, "stop requested", Status::Ok()};
      return {RoundResult::kFailed, heartbeat_.AbandonReason(), AbortedError("round ended")};
    case End::kSinkStopped:
      return {RoundResult::kFailed, "the round ended at this checkpoint: more workers join",
              Status::Ok()};
    case End::kFailed:
      // The model's own errors would recur in any round; the rest (a peer died, the
      // coordinator ended the round or could not be reached) is what a new round cures.
      if (r.failed_in == TrainingLoopResult::Part::kModel ||
          r.failed_in == TrainingLoopResult::Part::kObserver) {
        return {RoundResult::kFatal, r.status.ToString(), r.status};
      }
      return {RoundResult::kFailed, Abandon() ? heartbeat_.AbandonReason() : r.status.ToString(),
              r.status};
    case End::kOutOfTime:
    case End::kFinished:
      break;
  }
  const bool stage_done = r.global_step == stage_end && stage_end < total;
  if (!stage_done) SaveFinalState(a.rank());
  if (a.rank() == 0 && r.global_step == total) {
    return {RoundResult::kDone, "", Status::Ok()};  // the final commit ended the job
  }
  if (a.rank() == 0 && stage_done) {  // its commit ended the round for the next stage
    return {RoundResult::kStageDone, "", Status::Ok()};
  }
  // Every step is done; rank 0 commits the final checkpoint and the job succeeds.
  while (true) {
    if (stop_) return {RoundResult::kStopped, "stop requested", Status::Ok()};
    v1::HeartbeatRequest hb;
    *hb.mutable_scope() = scope;
    hb.set_global_step(r.global_step);
    StatusOr<v1::HeartbeatResponse> resp = client_.Heartbeat(hb, Ms(2000));
    if (resp.ok() && (resp->job_state() == v1::JOB_SUCCEEDED || resp->job_state() == v1::JOB_FAILED ||
                      resp->job_state() == v1::JOB_CANCELLED)) {
      return {RoundResult::kDone, "", Status::Ok()};
    }
    if (!resp.ok() && resp.status().code() == StatusCode::kAborted) {
      if (stage_done) return {RoundResult::kStageDone, "", Status::Ok()};
      return {RoundResult::kFailed, Abandon() ? heartbeat_.AbandonReason() : resp.status().ToString(),
              resp.status()};
    }
    if (heartbeat_.coordinator_lost()) {
      return {RoundResult::kFailed, heartbeat_.AbandonReason(), UnavailableError("coordinator lost")};
    }
    std::this_thread::sleep_for(Ms(20));
  }
}

namespace {

// Fault injection for the crash tests (tests/dist/service_test.cc): with
// NOCTUA_TEST_CRASH=POINT:STEP in its environment a worker kills itself with SIGKILL, as a
// kill -9 would, the first time it reaches POINT at global step STEP: "saved" (rank 0 wrote the
// checkpoint, not yet committed) or "committed" (the coordinator acknowledged the commit).
// Unset, this costs one getenv a checkpoint.
void CrashIfAsked(const char* point, int64_t global_step) {
  const char* want = std::getenv("NOCTUA_TEST_CRASH");
  if (want == nullptr || fmt::format("{}:{}", point, global_step) != want) return;
  spdlog::warn("NOCTUA_TEST_CRASH={}: killing this worker", want);
  ::raise(SIGKILL);
}

}  // namespace

StatusOr<bool> Worker::SaveAndCommit(const v1::JoinResponse& a, const v1::WorkerScope& scope,
                                     int64_t epoch, int64_t step_in_epoch, int64_t global_step,
                                     bool final) {
  const std::string dir = a.spec().checkpoint_dir() + "/" + a.job_id();
  NOCTUA_RETURN_IF_ERROR(MakeDirectories(dir));
  const std::string path = fmt::format("{}/step-{:08d}.nck", dir, global_step);
  NOCTUA_RETURN_IF_ERROR(model_->Save(path, epoch, global_step));
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return InternalError(path + ": vanished after writing");
  NOCTUA_ASSIGN_OR_RETURN(uint32_t crc, FileCrc32(path));
  CrashIfAsked("saved", global_step);
  v1::CommitCheckpointRequest req;
  *req.mutable_scope() = scope;
  v1::CheckpointRef* ref = req.mutable_checkpoint();
  ref->set_path(path);
  ref->set_size_bytes(st.st_size);
  ref->set_crc32(crc);
  ref->set_epoch(epoch);
  ref->set_step_in_epoch(step_in_epoch);
  ref->set_global_step(global_step);
  req.set_final(final);
  NOCTUA_ASSIGN_OR_RETURN(v1::CommitCheckpointResponse resp,
                          client_.Commit(req, [this] { return Abandon(); }));
  CrashIfAsked("committed", global_step);
  for (const std::string& old : resp.release_paths()) {
    if (old.compare(0, dir.size() + 1, dir + "/") == 0) ::unlink(old.c_str());
  }
  spdlog::debug("committed {}", path);
  return resp.round_ended();
}

void Worker::LogMicroBatch(const v1::JoinResponse& a, int64_t epoch, int64_t step,
                           int64_t global_step, int micro, int64_t count,
                           const std::vector<int64_t>& ids) {
  if (!sample_log_) return;
  std::string line = fmt::format(
      "{{\"job\":\"{}\",\"round\":{},\"rank\":{},\"world\":{},\"epoch\":{},\"step\":{},"
      "\"global_step\":{},\"micro\":{},\"count\":{},\"ids\":[{}]}}\n",
      a.job_id(), a.round(), a.rank(), a.world_size(), epoch, step, global_step, micro, count,
      fmt::join(ids, ","));
  std::fputs(line.c_str(), sample_log_);
  std::fflush(sample_log_);  // into the kernel before the step runs: survives kill -9
}

void Worker::SaveFinalState(int rank) {
  if (options_.final_state_dir.empty() || !model_) return;
  Status s = MakeDirectories(options_.final_state_dir);
  if (s.ok()) {
    s = model_->Save(fmt::format("{}/rank-{}.nck", options_.final_state_dir, rank), 0, 0);
  }
  if (!s.ok()) spdlog::error("--final-state-dir: {}", s.ToString());
}

}  // namespace noctua
