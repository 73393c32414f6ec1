// Test harness for the distributed service as processes: a coordinator and workers started
// from the built binaries on loopback (port 0), the Jobs API, the workers' sample logs, and
// a single-process replay of the committed updates with the same model.
#ifndef NOCTUA_TESTS_DIST_SERVICE_HARNESS_H_
#define NOCTUA_TESTS_DIST_SERVICE_HARNESS_H_

#include <sys/types.h>

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/util/status.h"
#include "noctua/v1/jobs.grpc.pb.h"
#include "core/train/sharding.h"
#include "worker/toy_regression.h"

namespace noctua {

// A child process; stdout and stderr go to `log_path`. It dies with the test (PDEATHSIG).
class Process {
 public:
  Process(const std::vector<std::string>& argv, const std::string& log_path);
  ~Process();
  pid_t pid() const { return pid_; }
  void Signal(int sig);
  // Exit code, 128 + signal for a signalled process, -1 if still running after the timeout.
  int Wait(double timeout_s);
  bool Running();

 private:
  pid_t pid_ = -1;
  int status_ = -1;
};

// One micro-batch as a worker logged it (--sample-log).
struct MicroBatchLog {
  int64_t round = 0, epoch = 0, step = 0, global_step = 0, count = 0;
  int rank = 0, world = 0, micro = 0;
  std::vector<int64_t> ids;
};

// Every line of the given logs; a torn last line (the writer was killed) is skipped.
std::vector<MicroBatchLog> ReadSampleLogs(const std::vector<std::string>& paths);

// The update of one optimiser step as it was committed: which round made it and each
// rank's micro-batches in order.
struct CommittedStep {
  int64_t round = 0, epoch = 0, step = 0, count = 0;
  int world = 0;
  std::vector<std::vector<std::vector<int64_t>>> micro;  // [rank][micro] -> ids
};

// For every global step 1..total the execution that counts: the one of the latest round that
// ran it (later rounds restart from a checkpoint and redo what came after it). Checks, as
// gtest failures: every step is present and complete (every rank with a share logged it),
// every pair of every epoch is in exactly one counted step, each round after the first
// starts right after a checkpoint step (a multiple of `checkpoint_every` or an epoch end).
std::map<int64_t, CommittedStep> CommittedLineage(const std::vector<MicroBatchLog>& logs,
                                                 const TrainSchedule& schedule,
                                                 int64_t checkpoint_every,
                                                 std::map<int64_t, int64_t>* round_restore);

// Replays `lineage` in one process: BeginEpoch at each new epoch; each step sums every rank's
// micro-batches (scaled by their share of the step) into one gradient, then takes the
// optimiser step; before each step every rank's input-mean buffer is rank 0's, as the
// workers' broadcast makes it.
std::unique_ptr<ToyRegressionModel> ReplayLineage(const std::map<int64_t, CommittedStep>& lineage,
                                                  const ToyRegressionOptions& options,
                                                  double learning_rate, double grad_clip_norm,
                                                  int64_t seed);

// Parameters and buffers of a saved toy model, in parameters() order then buffers().
std::vector<at::Tensor> LoadToyState(const std::string& path, const ToyRegressionOptions& options);
std::vector<at::Tensor> StateOf(ToyRegressionModel& model);
double MaxAbsDiff(const std::vector<at::Tensor>& a, const std::vector<at::Tensor>& b);

// A coordinator and its workers under one temporary directory.
class Cluster {
 public:
  explicit Cluster(const std::string& name);
  ~Cluster();

  const std::string& dir() const { return dir_; }
  // The jobs token (`noctua job`, Submit, Get) and the workers' own (rpc/token.h).
  const std::string& token() const { return token_; }
  std::string token_file() const { return dir_ + "/token"; }
  std::string worker_token_file() const { return dir_ + "/worker-token"; }
  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  std::string coordinator_log() const { return dir_ + "/coordinator.log"; }

  // Starts (or restarts) the coordinator on `port` (0: any; restarts reuse the last port).
  void StartCoordinator(bool reuse_port = false);
  Process* coordinator() { return coordinator_.get(); }
  // Starts a worker named `name` with a sample log and a final-state directory.
  Process* StartWorker(const std::string& name, const std::vector<std::string>& extra = {});
  Process* worker(const std::string& name) { return workers_.at(name).get(); }
  std::vector<std::string> sample_logs() const;
  std::string final_state_dir() const { return dir_ + "/final"; }

  StatusOr<std::string> Submit(const v1::JobSpec& spec);
  StatusOr<v1::JobStatus> Get(const std::string& job_id);
  // Polls until `done(status)` or the timeout; returns the last status seen.
  StatusOr<v1::JobStatus> WaitFor(const std::string& job_id,
                                  const std::function<bool(const v1::JobStatus&)>& done,
                                  double timeout_s);
  // Runs the `noctua` CLI with `args` (stdout+stderr captured); returns the exit code.
  int RunClient(const std::string& args, std::string* output);

 private:
  std::unique_ptr<v1::Jobs::Stub> Stub();

  std::string dir_, token_, worker_token_;
  int port_ = 0;
  std::unique_ptr<Process> coordinator_;
  int coordinator_starts_ = 0;
  std::map<std::string, std::unique_ptr<Process>> workers_;
};

}  // namespace noctua

#endif  // NOCTUA_TESTS_DIST_SERVICE_HARNESS_H_
