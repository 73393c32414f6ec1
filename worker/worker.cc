#include "worker/worker.h"

#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <thread>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/util/files.h"
#include "rpc/file_crc.h"
#include "worker/grad_reducer.h"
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

Ms MsOf(double seconds) {
  return std::chrono::duration_cast<Ms>(std::chrono::duration<double>(seconds));
}

std::string DefaultName() {
  char host[256] = {0};
  ::gethostname(host, sizeof(host) - 1);
  return fmt::format("{}:{}", host, ::getpid());
}

v1::WorkerScope ScopeOf(const std::string& job, const std::string& worker, int64_t round) {
  v1::WorkerScope s;
  s.set_job_id(job);
  s.set_worker_id(worker);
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
    const v1::WorkerScope scope = ScopeOf(joined->job_id(), worker_id_, joined->round());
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
  LeaveQuietly(ScopeOf(job_id_, worker_id_, 0), "stop requested", false);
  return Status::Ok();
}

StatusOr<v1::JoinResponse> Worker::JoinUntilAssigned(int64_t failed_round,
                                                      const std::string& reason,
                                                      int64_t unloadable_restore_step) {
  v1::JoinRequest req;
  req.set_worker_id(worker_id_);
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
    req.set_worker_id(worker_id_);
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
  // A fresh model every round, also before loading a checkpoint: what a previous round left
  // (e.g. optimiser state for parameters the checkpoint has none for) must not survive.
  model_.reset();
  StatusOr<std::unique_ptr<DataParallelModel>> m = registry_->Create(ctx);
  if (!m.ok()) {
    *failure = RoundResult::kUnrunnable;
    return m.status();
  }
  model_ = std::move(*m);
  if (restore.path().empty()) return Status::Ok();
  // A file this worker cannot read at all (missing, no permission) is its own problem: it
  // cannot take part. A file it reads but finds damaged is the checkpoint's: the coordinator
  // sets it aside and restores an older one.
  *failure = RoundResult::kFatal;
  StatusOr<uint32_t> crc = FileCrc32(restore.path());
  if (!crc.ok()) return crc.status().WithContext("restore checkpoint");
  *failure = RoundResult::kBadRestore;
  if (*crc != restore.crc32()) {
    return DataLossError(fmt::format("restore checkpoint {}: crc32 {:08x}, committed as {:08x}",
                                     restore.path(), *crc, restore.crc32()));
  }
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
  const v1::WorkerScope scope = ScopeOf(a.job_id(), worker_id_, a.round());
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
  heartbeat_.SetScope(ScopeOf(a.job_id(), worker_id_, 0), a.heartbeat_interval_s());
  return result;
}

Worker::RoundResult Worker::Train(const v1::JoinResponse& a, const v1::WorkerScope& scope,
                                  const NoctuaConfig& config, CommGroup* group) {
  const Ms timeout = MsOf(a.spec().collective_timeout_s());
  const auto abandon = [this] { return Abandon(); };
  const auto failed = [&](const Status& s) {
    return RoundResult{RoundResult::kFailed, Abandon() ? heartbeat_.AbandonReason() : s.ToString(), s};
  };
  const auto fatal = [](const Status& s) { return RoundResult{RoundResult::kFatal, s.ToString(), s}; };

  const std::vector<at::Tensor> params = model_->parameters();
  const std::vector<at::Tensor> buffers = model_->buffers();
  {
    std::vector<at::Tensor> all = params;
    all.insert(all.end(), buffers.begin(), buffers.end());
    if (Status s = BroadcastFromRank0(all, group, abandon, timeout); !s.ok()) return failed(s);
  }
  std::unique_ptr<GradReducer> reducer;
  const std::vector<std::string> names = model_->LossNames();
  const at::Device device = params.empty() ? at::Device(at::kCPU) : params.front().device();

  const int64_t spe = a.steps_per_epoch();
  const int64_t epochs = config.train.epochs;
  const int64_t total = epochs * spe;
  const bool fresh = a.restore().path().empty();
  int64_t epoch = fresh ? 0 : a.restore().epoch();
  int64_t global_step = fresh ? 0 : a.restore().global_step();
  const int64_t micro = a.spec().micro_batch_size();
  const int64_t every = a.spec().checkpoint_every_steps();

  for (; epoch < epochs; ++epoch) {
    if (Status s = model_->BeginEpoch(epoch); !s.ok()) return fatal(s);
    // Laid out per epoch: a new stage may train other parameters.
    reducer.reset();
    reducer = std::make_unique<GradReducer>(model_->parameters(), group,
                                            static_cast<int64_t>(options_.bucket_mb * (1 << 20)),
                                            options_.overlap);
    v1::GetAssignmentRequest areq;
    *areq.mutable_scope() = scope;
    areq.set_epoch(epoch);
    StatusOr<v1::Assignment> assignment = client_.GetAssignment(areq, abandon);
    if (!assignment.ok()) return failed(assignment.status());
    for (const v1::StepShard& shard : assignment->steps()) {
      if (stop_) return {RoundResult::kStopped, "stop requested", Status::Ok()};
      if (Abandon()) return {RoundResult::kFailed, heartbeat_.AbandonReason(), AbortedError("round ended")};
      const auto t0 = std::chrono::steady_clock::now();
      model_->ZeroGrad();
      const std::vector<int64_t> ids(shard.sample_ids().begin(), shard.sample_ids().end());
      const int64_t n = static_cast<int64_t>(ids.size());
      const int64_t count = shard.global_count();
      const int64_t m = micro > 0 ? micro : std::max<int64_t>(n, 1);
      const int64_t micro_batches = (n + m - 1) / m;
      std::vector<double> weighted(names.size(), 0.0);
      for (int64_t k = 0; k < micro_batches; ++k) {
        const std::vector<int64_t> part(ids.begin() + k * m, ids.begin() + std::min(n, (k + 1) * m));
        LogMicroBatch(a, epoch, shard.step(), global_step + 1, static_cast<int>(k), count, part);
        if (k + 1 == micro_batches) reducer->ArmFinalBackward();
        const double w = static_cast<double>(part.size()) / static_cast<double>(count);
        StatusOr<std::map<std::string, double>> losses = model_->ForwardBackward(part, w);
        if (!losses.ok()) return fatal(losses.status());
        for (size_t i = 0; i < names.size(); ++i) {
          auto it = losses->find(names[i]);
          if (it == losses->end()) {
            return fatal(InternalError("the model returned no loss named '" + names[i] + "'"));
          }
          weighted[i] += w * it->second;
        }
      }
      if (Status s = reducer->Finish(abandon, timeout); !s.ok()) return failed(s);
      at::Tensor loss_sum = at::tensor(weighted, at::TensorOptions().dtype(at::kDouble)).to(device);
      if (Status s = WaitForWork(group->AllReduceSum(loss_sum), abandon, timeout); !s.ok()) {
        return failed(s);
      }
      if (Status s = model_->OptimizerStep(); !s.ok()) return fatal(s);
      // Buffers (batch-norm statistics) each rank updated from its own micro-batches: rank
      // 0's win, as in DDP, so that parameters and buffers agree after every step.
      if (!buffers.empty()) {
        if (Status s = BroadcastFromRank0(buffers, group, abandon, timeout); !s.ok()) return failed(s);
      }
      ++global_step;
      const int64_t done_in_epoch = shard.step() + 1;
      heartbeat_.SetStep(global_step);
      if (a.rank() != 0) continue;

      v1::ProgressReport report;
      *report.mutable_scope() = scope;
      report.set_epoch(epoch);
      report.set_step_in_epoch(done_in_epoch);
      report.set_global_step(global_step);
      const at::Tensor cpu_losses = loss_sum.cpu();
      for (size_t i = 0; i < names.size(); ++i) {
        (*report.mutable_losses())[names[i]] = cpu_losses[static_cast<int64_t>(i)].item<double>();
      }
      report.set_pairs(count);
      report.set_step_seconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      reporter_->Post(std::move(report));

      const bool epoch_end = done_in_epoch == spe;
      if (epoch_end || (every > 0 && global_step % every == 0)) {
        const bool final = global_step == total;
        StatusOr<bool> round_ended =
            SaveAndCommit(a, scope, epoch_end ? epoch + 1 : epoch, epoch_end ? 0 : done_in_epoch,
                          global_step, final);
        if (!round_ended.ok() && final) {
          // The commit may have landed and only its answer got lost (a retry then finds the
          // job already finished): ask.
          v1::HeartbeatRequest hb;
          *hb.mutable_scope() = scope;
          StatusOr<v1::HeartbeatResponse> r = client_.Heartbeat(hb, Ms(5000));
          if (r.ok() && r->job_state() == v1::JOB_SUCCEEDED) round_ended = false;
        }
        if (!round_ended.ok()) return failed(round_ended.status());
        if (final) {
          SaveFinalState(a.rank());
          return {RoundResult::kDone, "", Status::Ok()};
        }
        if (*round_ended) {
          return {RoundResult::kFailed, "the round ended at this checkpoint: more workers join",
                  Status::Ok()};
        }
      }
    }
  }

  // Every step is done; rank 0 commits the final checkpoint and the job succeeds.
  SaveFinalState(a.rank());
  while (true) {
    if (stop_) return {RoundResult::kStopped, "stop requested", Status::Ok()};
    v1::HeartbeatRequest hb;
    *hb.mutable_scope() = scope;
    hb.set_global_step(global_step);
    StatusOr<v1::HeartbeatResponse> resp = client_.Heartbeat(hb, Ms(2000));
    if (resp.ok() && (resp->job_state() == v1::JOB_SUCCEEDED || resp->job_state() == v1::JOB_FAILED ||
                      resp->job_state() == v1::JOB_CANCELLED)) {
      return {RoundResult::kDone, "", Status::Ok()};
    }
    if (!resp.ok() && resp.status().code() == StatusCode::kAborted) return failed(resp.status());
    if (heartbeat_.coordinator_lost()) return failed(UnavailableError("coordinator lost"));
    std::this_thread::sleep_for(Ms(20));
  }
}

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
