// JobStore: every job the coordinator holds, the workers serving them, rounds, shards,
// progress and checkpoint commits (docs/distributed.md). The gRPC services are thin
// adapters over it; tests drive it directly.
//
// Persistence: every durable change (submission, round start, checkpoint commit, terminal
// state) is appended to the Journal and fsynced before it takes effect in memory, through
// the same Apply() that replays the journal at start-up, so a restarted coordinator
// rebuilds exactly what it had acknowledged. Worker membership is not persisted: after a
// restart every job waits for workers to Join again and its next round restores the last
// committed checkpoint. Round numbers keep increasing across restarts, so calls from
// workers of a round before the restart are stale (ABORTED).
//
// Rounds: a job's round starts when at least min_workers wait and either max_workers wait,
// or the members of the round that just ended have all come back (or were declared dead),
// or the rendezvous grace has passed since min_workers were first waiting. A round ends when
// a member misses its heartbeat deadline, leaves, reports that it abandoned the round, or at
// a checkpoint commit when waiting workers can join.
//
// Thread-safety: every public method may be called from any thread; one mutex guards the
// state. Join and WatchNext block (with a bound) on a condition variable.
#ifndef NOCTUA_SERVER_COORDINATOR_JOB_STORE_H_
#define NOCTUA_SERVER_COORDINATOR_JOB_STORE_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/util/status.h"
#include "noctua/v1/jobs.pb.h"
#include "noctua/v1/workers.pb.h"
#include "server/coordinator/job_spec.h"
#include "server/coordinator/journal.h"
#include "server/coordinator/round_store.h"

namespace noctua {

enum class CheckpointVerification { kNone, kSize, kCrc32 };

struct JobStoreOptions {
  std::string state_dir;  // journal and snapshot live here
  // What the coordinator checks of a committed checkpoint file (it must see the storage
  // for kSize and kCrc32). Workers check the crc32 again before they restore one.
  CheckpointVerification verify = CheckpointVerification::kCrc32;
  int64_t compact_after_records = 2000;
  // Start from the whole records before damage in the journal instead of refusing to
  // (JournalOpenOptions::salvage; --salvage-journal).
  bool salvage_journal = false;
  // Where submitted jobs' data_path and checkpoint_dir may point (CheckJobPaths; empty:
  // anywhere). Checked at submission only: jobs already journaled keep their paths.
  JobPathRoots roots;
  // Monotonic time for deadlines and grace periods; tests pass a fake. Wall-clock times in
  // statuses always come from the system clock.
  std::function<std::chrono::steady_clock::time_point()> clock;
};

class JobStore {
 public:
  using TimePoint = std::chrono::steady_clock::time_point;
  using CancelCheck = std::function<bool()>;

  // Opens the journal in options.state_dir and replays it.
  static StatusOr<std::unique_ptr<JobStore>> Open(JobStoreOptions options);
  ~JobStore();

  // ---- Jobs service ----
  StatusOr<v1::JobStatus> Submit(const v1::JobSpec& spec);
  StatusOr<v1::JobStatus> Get(const std::string& job_id);
  std::vector<v1::JobStatus> List(bool include_finished);
  StatusOr<v1::JobStatus> Cancel(const std::string& job_id, const std::string& reason);
  // Events after *cursor (0 at the start of a watch: a SNAPSHOT first), waiting up to
  // `wait` for one; advances *cursor. Consecutive progress events are merged into the
  // latest one. Empty when nothing happened in time.
  StatusOr<std::vector<v1::JobEvent>> WatchNext(const std::string& job_id, uint64_t* cursor,
                                                std::chrono::milliseconds wait,
                                                const CancelCheck& cancelled);

  // ---- Workers service ----
  StatusOr<v1::JoinResponse> Join(const v1::JoinRequest& request,
                                  std::chrono::milliseconds wait, const CancelCheck& cancelled);
  StatusOr<v1::HeartbeatResponse> Heartbeat(const v1::HeartbeatRequest& request);
  StatusOr<v1::Assignment> GetAssignment(const v1::GetAssignmentRequest& request);
  StatusOr<v1::ProgressAck> ReportProgress(const v1::ProgressReport& request);
  StatusOr<v1::CommitCheckpointResponse> Commit(const v1::CommitCheckpointRequest& request);
  Status Leave(const v1::LeaveRequest& request);
  // The RoundStore scope of a current member's round; ABORTED for a stale scope.
  StatusOr<std::string> StoreScope(const v1::WorkerScope& scope);
  RoundStore& round_store() { return round_store_; }

  // Heartbeat deadlines, rejoin deadlines, rendezvous grace and max_wait_s: the monitor
  // thread calls this every few tens of milliseconds.
  void Tick();
  // Wakes every blocked Join/WatchNext (they return UNAVAILABLE) and closes the store.
  void Shutdown();

 private:
  enum class WorkerState { kIdle, kWaiting, kMember, kRejoining };
  struct Worker {
    std::string id, name, host, device, job_id;
    std::string key;  // the member key Join gave it (random; compared in constant time)
    WorkerState state = WorkerState::kIdle;
    int64_t join_seq = 0;  // order of arrival in the job's waiting list; lower = earlier rank
    int rank = -1;
    TimePoint deadline;   // declared dead after this without a call
    TimePoint rejoin_by;  // kRejoining: no longer waited for after this
    int64_t last_step = 0;
  };
  struct Event {
    uint64_t seq;
    v1::JobEvent::Kind kind;
    std::string text;
  };
  struct Job {
    std::string id;
    v1::JobSpec spec;
    JobPlan plan;
    v1::JobState state = v1::JOB_PENDING;
    std::string message;
    int64_t round = 0;
    bool round_active = false;
    std::vector<std::string> members;  // worker ids by rank, current round
    std::vector<v1::Member> last_members;
    bool expect_known = false;  // the last round ended with known survivors
    std::optional<TimePoint> min_reached_at, short_since;
    int64_t restore_step = -1;
    std::deque<v1::CheckpointRef> committed;  // oldest first
    int64_t rounds_started = 0;
    double submit_time = 0, start_time = 0, end_time = 0;
    // Progress (not persisted beyond the last checkpoint).
    int64_t epoch = 0, step_in_epoch = 0, global_step = 0;
    std::map<std::string, double> losses;
    std::deque<std::pair<double, int64_t>> rate_window;  // (wall time, pairs done so far)
    int64_t pairs_done = 0;
    // Cached epoch permutations.
    std::map<int64_t, std::vector<int64_t>> permutations;
    std::deque<Event> events;
    uint64_t next_event = 1;
    // The restore point of the current round.
    int64_t restore_epoch = 0, restore_step_in_epoch = 0;
    // The journal records that rebuild this job (for compaction).
    v1::JournalRecord submitted_record;
    std::optional<v1::JournalRecord> round_record, state_record;
    std::deque<v1::JournalRecord> commit_records;
    std::deque<v1::JournalRecord> rejected_records;  // the last kKeptRejections, oldest first
  };

  JobStore(JobStoreOptions options, std::unique_ptr<Journal> journal);

  TimePoint Now() const { return options_.clock(); }
  static double WallNow();
  static bool Terminal(v1::JobState s) {
    return s == v1::JOB_SUCCEEDED || s == v1::JOB_FAILED || s == v1::JOB_CANCELLED;
  }
  static std::string ScopeName(const std::string& job_id, int64_t round);

  // mu_ held for all below.
  Status Persist(v1::JournalRecord record);  // journal first, then Apply
  Status Apply(const v1::JournalRecord& record, bool replaying);
  void MaybeCompact();
  std::vector<v1::JournalRecord> LiveRecords() const;
  void AddEvent(Job* job, v1::JobEvent::Kind kind, std::string text);
  v1::JobStatus StatusOf(const Job& job) const;
  Status FailJob(Job* job, const std::string& why);
  Status SetTerminal(Job* job, v1::JobState state, const std::string& why);
  void EndRound(Job* job, const std::string& why, const std::string& culprit);
  // A member of the job's current round could not load its restore checkpoint (at
  // global step `step`): journals the rejection, so that the next round restores the commit
  // before it. A report about anything but the newest commit changes nothing.
  void RejectRestore(Job* job, const Worker& reporter, int64_t step, const std::string& why);
  void MaybeFormRound(Job* job);
  Job* PickJobFor(const Worker& w);
  // Checks a member's scope: the job and worker on success.
  StatusOr<std::pair<Job*, Worker*>> CheckMember(const v1::WorkerScope& scope);
  // OK when `key` is the member key Join gave `w`; PERMISSION_DENIED otherwise.
  static Status CheckKey(const Worker& w, const std::string& key);
  void FillAssigned(const Job& job, const Worker& w, v1::JoinResponse* out) const;
  // Epoch `epoch`'s sample order: that of epoch (epoch mod train.epochs), so every stage
  // trains its epochs in the order of the first stage's (as `noctua train --local` does).
  const std::vector<int64_t>& Permutation(Job* job, int64_t epoch);
  std::string NewWorkerId();
  void ForgetWorker(const std::string& id);

  const JobStoreOptions options_;
  std::unique_ptr<Journal> journal_;
  RoundStore round_store_;

  std::mutex mu_;
  std::condition_variable cv_;
  bool shutting_down_ = false;
  std::map<std::string, std::unique_ptr<Job>> jobs_;  // by id; ids sort by submission
  std::vector<std::string> job_order_;
  int64_t next_job_number_ = 1;
  std::map<std::string, Worker> workers_;
  std::vector<std::string> released_;  // checkpoint paths dropped by the last commit Apply
  int64_t next_join_seq_ = 1;
  uint64_t random_state_;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_COORDINATOR_JOB_STORE_H_
