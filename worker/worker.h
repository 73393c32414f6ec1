// Worker: one data-parallel training rank (docs/distributed.md, "The worker").
//
//   Join -> (round assigned) -> build or load the model -> set up the collective group from
//   the coordinator's store -> broadcast rank 0's parameters and buffers -> for each epoch:
//   GetAssignment, then for each step: forward/backward over the micro-batches (gradients
//   bucketed and all-reduced while the last backward runs), reduce the losses, optimiser
//   step, broadcast rank 0's buffers; rank 0 reports progress and writes + commits
//   checkpoints.
//
// A round is abandoned, and the worker Joins again (the next round restores the last
// committed checkpoint), when a collective fails (a peer died), the coordinator says the
// round is stale, or it stays unreachable. Run() returns when the job is done, when no job
// is left (unless keep_serving), on RequestStop() (after finishing the step in progress and
// leaving the group), or on an error that retrying cannot fix.
// Thread-safety: Run() on one thread; RequestStop() from any thread (a signal watcher).
#ifndef NOCTUA_WORKER_WORKER_H_
#define NOCTUA_WORKER_WORKER_H_

#include <atomic>
#include <cstdio>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "core/train/train_step.h"
#include "core/util/status.h"
#include "worker/coordinator_client.h"
#include "worker/heartbeat.h"
#include "worker/model_registry.h"
#include "worker/process_group.h"

namespace noctua {

class ProgressReporter;

struct WorkerOptions {
  std::string name;            // for listings; default host:pid
  std::string host = "127.0.0.1";  // address this worker's collective connections bind
  std::string device = "cpu";  // cpu -> Gloo; cuda[:N] -> NCCL
  std::string job_id;          // serve only this job (default: whichever needs workers)
  std::string token;           // shared token (empty: none)
  double coordinator_timeout_s = 60;  // give up after the coordinator is unreachable this long
  double bucket_mb = 25;       // gradient bucket size
  bool overlap = true;         // start all-reduces during backward
  bool keep_serving = false;   // after a job ends (or when none needs workers) look again
  std::string sample_log;      // append one JSON line per micro-batch (audit of sample ids)
  std::string final_state_dir; // save each rank's final model state as rank-<r>.nck here
};

class Worker {
 public:
  // `registry` must outlive the worker.
  Worker(WorkerOptions options, std::shared_ptr<grpc::Channel> channel,
         const ModelRegistry* registry);
  ~Worker();

  Status Run();
  void RequestStop() { stop_ = true; }

 private:
  struct RoundResult {
    // kBadRestore: the round's restore checkpoint is not intact; the coordinator is told so
    // with the next Join and restores an older one.
    // kStageDone: the round trained its stage to the end and the coordinator ended it there;
    // the next stage's round follows.
    enum Kind { kDone, kStageDone, kFailed, kStopped, kUnrunnable, kFatal, kBadRestore } kind;
    std::string why;
    Status status;
  };

  StatusOr<v1::JoinResponse> JoinUntilAssigned(int64_t failed_round, const std::string& reason,
                                               int64_t unloadable_restore_step);
  RoundResult RunRound(const v1::JoinResponse& assigned);
  RoundResult Train(const v1::JoinResponse& assigned, const v1::WorkerScope& scope,
                    const NoctuaConfig& config, CommGroup* group);
  Status PrepareModel(const v1::JoinResponse& assigned, const NoctuaConfig& config,
                      RoundResult::Kind* failure_kind);
  StatusOr<bool> SaveAndCommit(const v1::JoinResponse& assigned, const v1::WorkerScope& scope,
                               int64_t epoch, int64_t step_in_epoch, int64_t global_step,
                               bool final);
  void LogMicroBatch(const v1::JoinResponse& a, int64_t epoch, int64_t step, int64_t global_step,
                     int micro, int64_t count, const std::vector<int64_t>& ids);
  void SaveFinalState(int rank);
  void LeaveQuietly(const v1::WorkerScope& scope, const std::string& reason, bool unrunnable);
  bool Abandon() const;

  WorkerOptions options_;
  const ModelRegistry* registry_;
  CoordinatorClient client_;
  HeartbeatThread heartbeat_;
  std::unique_ptr<ProgressReporter> reporter_;
  GroupReaper reaper_;
  std::atomic<bool> stop_{false};
  std::string worker_id_;
  std::string member_key_;  // Join's proof that worker_id_ is this worker's (never logged)
  std::string job_id_;  // the job being served
  std::unique_ptr<DataParallelModel> model_;
  FILE* sample_log_ = nullptr;
};

}  // namespace noctua

#endif  // NOCTUA_WORKER_WORKER_H_
