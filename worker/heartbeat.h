// HeartbeatThread: calls Workers.Heartbeat every interval for the worker's current scope and
// records what it learns, for the training loop to read between (and during) collectives:
// the round went stale (ABORTED), the job reached a terminal state, or the coordinator has
// been unreachable for longer than `unreachable_after_s`.
// Thread-safety: all methods are thread-safe.
#ifndef NOCTUA_WORKER_HEARTBEAT_H_
#define NOCTUA_WORKER_HEARTBEAT_H_

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>

#include "noctua/v1/workers.pb.h"
#include "worker/coordinator_client.h"

namespace noctua {

class HeartbeatThread {
 public:
  HeartbeatThread(CoordinatorClient* client, double unreachable_after_s);
  ~HeartbeatThread();

  // Beats for `scope` from now on (round 0 while waiting); clears what was learnt.
  void SetScope(const v1::WorkerScope& scope, double interval_s);
  void SetStep(int64_t global_step) { step_ = global_step; }
  void Stop();

  bool round_stale() const { return stale_; }
  bool coordinator_lost() const { return lost_; }
  v1::JobState job_state() const { return state_; }
  bool job_terminal() const;
  // Why the round should be abandoned, if it should ("" otherwise).
  std::string AbandonReason() const;

 private:
  void Loop();

  CoordinatorClient* client_;
  const double unreachable_after_s_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  v1::WorkerScope scope_;
  double interval_s_ = 1.0;
  uint64_t generation_ = 0;
  bool stop_ = false;
  std::atomic<int64_t> step_{0};
  std::atomic<bool> stale_{false}, lost_{false};
  std::atomic<v1::JobState> state_{v1::JOB_STATE_UNSPECIFIED};
  std::string stale_message_;  // mu_
  std::thread thread_;
};

}  // namespace noctua

#endif  // NOCTUA_WORKER_HEARTBEAT_H_
