#include "server/coordinator/job_store.h"

#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <random>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/util/files.h"
#include "rpc/file_crc.h"
#include "rpc/token.h"

namespace noctua {
namespace {

constexpr std::chrono::milliseconds kMaxCallWait(10000);
constexpr std::chrono::milliseconds kWaitSlice(100);
constexpr size_t kMaxEvents = 512;
constexpr size_t kRateWindow = 32;
constexpr size_t kKeptRejections = 8;  // JobStatus.rejected_checkpoints

std::chrono::steady_clock::duration Seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(s));
}

std::string StateName(v1::JobState s) {
  std::string n = v1::JobState_Name(s);
  return n.rfind("JOB_", 0) == 0 ? n.substr(4) : n;
}

bool ValidWorkerId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (char c : id) {
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
          c == '-' || c == '_' || c == '.' || c == ':')) {
      return false;
    }
  }
  return true;
}

}  // namespace

JobStore::JobStore(JobStoreOptions options, std::unique_ptr<Journal> journal)
    : options_(std::move(options)), journal_(std::move(journal)) {
  std::random_device rd;
  random_state_ = (static_cast<uint64_t>(rd()) << 32) ^ rd() ^
                  static_cast<uint64_t>(std::chrono::system_clock::now().time_since_epoch().count());
}

JobStore::~JobStore() { Shutdown(); }

double JobStore::WallNow() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string JobStore::ScopeName(const std::string& job_id, int64_t round) {
  return fmt::format("job/{}/round/{}/", job_id, round);
}

StatusOr<std::unique_ptr<JobStore>> JobStore::Open(JobStoreOptions options) {
  if (!options.clock) options.clock = [] { return std::chrono::steady_clock::now(); };
  std::vector<v1::JournalRecord> replay;
  NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<Journal> journal,
                          Journal::Open(options.state_dir, &replay,
                                        JournalOpenOptions{options.salvage_journal}));
  std::unique_ptr<JobStore> store(new JobStore(std::move(options), std::move(journal)));
  std::lock_guard<std::mutex> lock(store->mu_);
  for (const v1::JournalRecord& r : replay) {
    NOCTUA_RETURN_IF_ERROR(
        store->Apply(r, /*replaying=*/true).WithContext(fmt::format("journal record {}", r.seq())));
  }
  int resumed = 0, finished = 0;
  for (const std::string& id : store->job_order_) {
    Job* job = store->jobs_[id].get();
    if (Terminal(job->state)) continue;
    // The final commit and SUCCEEDED are two records: a crash (or a failed append) between
    // them leaves a job whose last step is committed and which no worker will ever train
    // again. Finish it here instead of waiting for workers forever.
    if (!job->committed.empty() &&
        job->committed.back().global_step() == job->plan.schedule.total_steps()) {
      NOCTUA_RETURN_IF_ERROR(
          store->SetTerminal(job, v1::JOB_SUCCEEDED,
                             "finished on restart: its final checkpoint had been committed")
              .WithContext(id));
      ++finished;
      continue;
    }
    ++resumed;
    job->state = v1::JOB_PENDING;
    store->AddEvent(job, v1::JobEvent::MEMBERSHIP,
                    fmt::format("coordinator restarted: waiting for workers (next round {}, {})",
                                job->round + 1,
                                job->committed.empty()
                                    ? std::string("no checkpoint yet")
                                    : fmt::format("checkpoint step {}",
                                                  job->committed.back().global_step())));
  }
  if (!replay.empty()) {
    spdlog::info("state: {} journal records replayed, {} jobs ({} to resume, {} finished)",
                 replay.size(), store->jobs_.size(), resumed, finished);
  }
  return store;
}

// ---- Persistence ---------------------------------------------------------------------------

Status JobStore::Persist(v1::JournalRecord record) {
  record.set_time(WallNow());
  NOCTUA_RETURN_IF_ERROR(journal_->Append(&record).WithContext("coordinator journal"));
  NOCTUA_RETURN_IF_ERROR(Apply(record, /*replaying=*/false));
  MaybeCompact();
  return Status::Ok();
}

Status JobStore::Apply(const v1::JournalRecord& r, bool replaying) {
  if (r.change_case() == v1::JournalRecord::kSubmitted) {
    if (jobs_.count(r.job_id())) return DataLossError("job " + r.job_id() + " submitted twice");
    auto job = std::make_unique<Job>();
    job->id = r.job_id();
    StatusOr<v1::JobSpec> spec = ValidateJobSpec(r.submitted(), &job->plan);
    if (spec.ok()) {
      job->spec = *spec;
    } else {  // a spec this version no longer accepts: keep the job visible, failed
      job->spec = r.submitted();
      job->state = v1::JOB_FAILED;
      job->message = "stored spec is no longer valid: " + spec.status().message();
    }
    job->submit_time = r.time();
    job->submitted_record = r;
    int n = 0;
    if (std::sscanf(r.job_id().c_str(), "job-%d", &n) == 1) {
      next_job_number_ = std::max<int64_t>(next_job_number_, n + 1);
    }
    job_order_.push_back(job->id);
    jobs_[r.job_id()] = std::move(job);
    return Status::Ok();
  }
  auto it = jobs_.find(r.job_id());
  if (it == jobs_.end()) return DataLossError("record for unknown job " + r.job_id());
  Job* job = it->second.get();
  switch (r.change_case()) {
    case v1::JournalRecord::kRoundStarted: {
      const auto& rs = r.round_started();
      job->round = rs.round();
      ++job->rounds_started;
      if (job->start_time == 0) job->start_time = r.time();
      job->last_members.assign(rs.members().begin(), rs.members().end());
      job->restore_step = rs.restore_global_step();
      job->round_record = r;
      return Status::Ok();
    }
    case v1::JournalRecord::kCommitted: {
      const v1::CheckpointRef& c = r.committed();
      job->committed.push_back(c);
      job->commit_records.push_back(r);
      released_.clear();
      while (static_cast<int>(job->committed.size()) > std::max(1, job->spec.keep_checkpoints())) {
        released_.push_back(job->committed.front().path());
        job->committed.pop_front();
        job->commit_records.pop_front();
      }
      if (c.global_step() >= job->global_step) {
        job->global_step = c.global_step();
        job->epoch = c.epoch();
        job->step_in_epoch = c.step_in_epoch();
      }
      return Status::Ok();
    }
    case v1::JournalRecord::kRejected: {
      const v1::CheckpointRef& bad = r.rejected().checkpoint();
      for (size_t i = 0; i < job->committed.size(); ++i) {
        if (job->committed[i].global_step() == bad.global_step() &&
            job->committed[i].path() == bad.path()) {
          job->committed.erase(job->committed.begin() + static_cast<std::ptrdiff_t>(i));
          job->commit_records.erase(job->commit_records.begin() + static_cast<std::ptrdiff_t>(i));
          break;
        }
      }
      // Progress goes back to the restore point the next round starts from.
      if (job->committed.empty()) {
        job->global_step = job->epoch = job->step_in_epoch = 0;
      } else {
        job->global_step = job->committed.back().global_step();
        job->epoch = job->committed.back().epoch();
        job->step_in_epoch = job->committed.back().step_in_epoch();
      }
      job->rejected_records.push_back(r);
      while (job->rejected_records.size() > kKeptRejections) job->rejected_records.pop_front();
      return Status::Ok();
    }
    case v1::JournalRecord::kState: {
      job->state = r.state().state();
      job->message = r.state().message();
      if (Terminal(job->state)) job->end_time = r.time();
      job->state_record = r;
      return Status::Ok();
    }
    default:
      (void)replaying;
      return DataLossError("record without a change");
  }
}

std::vector<v1::JournalRecord> JobStore::LiveRecords() const {
  std::vector<v1::JournalRecord> out;
  for (const std::string& id : job_order_) {
    const Job& job = *jobs_.at(id);
    out.push_back(job.submitted_record);
    if (job.round_record) out.push_back(*job.round_record);
    for (const auto& c : job.commit_records) out.push_back(c);
    for (const auto& c : job.rejected_records) out.push_back(c);
    if (job.state_record) out.push_back(*job.state_record);
  }
  std::sort(out.begin(), out.end(),
            [](const v1::JournalRecord& a, const v1::JournalRecord& b) { return a.seq() < b.seq(); });
  return out;
}

void JobStore::MaybeCompact() {
  if (journal_->records_in_log() < options_.compact_after_records) return;
  if (Status s = journal_->Compact(LiveRecords()); !s.ok()) {
    spdlog::error("journal compaction failed (the log keeps growing): {}", s.ToString());
  }
}

// ---- Helpers ------------------------------------------------------------------------------

void JobStore::AddEvent(Job* job, v1::JobEvent::Kind kind, std::string text) {
  if (!text.empty()) spdlog::info("{}: {}", job->id, text);
  job->events.push_back(Event{job->next_event++, kind, std::move(text)});
  while (job->events.size() > kMaxEvents) job->events.pop_front();
  cv_.notify_all();
}

v1::JobStatus JobStore::StatusOf(const Job& job) const {
  v1::JobStatus st;
  st.set_job_id(job.id);
  *st.mutable_spec() = job.spec;
  st.set_state(job.state);
  st.set_message(job.message);
  st.set_round(job.round);
  if (job.round_active) {
    st.set_world_size(static_cast<int32_t>(job.members.size()));
    for (const std::string& id : job.members) {
      const Worker& w = workers_.at(id);
      v1::Member* m = st.add_members();
      m->set_worker_id(w.id);
      m->set_name(w.name);
      m->set_rank(w.rank);
      m->set_host(w.host);
    }
  }
  st.set_epoch(job.epoch);
  st.set_step_in_epoch(job.step_in_epoch);
  st.set_global_step(job.global_step);
  st.set_steps_per_epoch(job.plan.schedule.steps_per_epoch());
  st.set_total_steps(job.plan.schedule.total_steps());
  st.set_stage(job.plan.StageOf(job.global_step));
  for (const auto& [k, v] : job.losses) (*st.mutable_losses())[k] = v;
  double rate = 0;
  if (job.rate_window.size() >= 2) {
    const double dt = job.rate_window.back().first - job.rate_window.front().first;
    const double dp = static_cast<double>(job.rate_window.back().second - job.rate_window.front().second);
    if (dt > 0) rate = dp / dt;
  }
  st.set_pairs_per_second(rate);
  const int64_t remaining = job.plan.schedule.total_steps() - job.global_step;
  st.set_eta_seconds(Terminal(job.state) ? 0
                     : rate > 0
                         ? static_cast<double>(remaining * job.plan.schedule.global_batch) / rate
                         : -1);
  if (!job.committed.empty()) *st.mutable_last_checkpoint() = job.committed.back();
  for (const v1::JournalRecord& r : job.rejected_records) {
    *st.add_rejected_checkpoints() = r.rejected();
  }
  st.set_rounds_started(job.rounds_started);
  st.set_submit_time(job.submit_time);
  st.set_start_time(job.start_time);
  st.set_end_time(job.end_time);
  int waiting = 0;
  for (const auto& [id, w] : workers_) {
    if (w.job_id == job.id && w.state == WorkerState::kWaiting) ++waiting;
  }
  st.set_waiting_workers(waiting);
  return st;
}

std::string JobStore::NewWorkerId() {
  std::mt19937_64 rng(random_state_);
  random_state_ = rng();
  return fmt::format("w-{:016x}", rng());
}

void JobStore::ForgetWorker(const std::string& id) { workers_.erase(id); }

Status JobStore::CheckKey(const Worker& w, const std::string& key) {
  if (ConstantTimeEquals(key, w.key)) return Status::Ok();
  return PermissionDeniedError(fmt::format(
      "worker '{}': {} member key (the id belongs to the worker Join gave it to; join without "
      "a worker_id to be given one)",
      w.id, key.empty() ? "no" : "wrong"));
}

Status JobStore::SetTerminal(Job* job, v1::JobState state, const std::string& why) {
  v1::JournalRecord rec;
  rec.set_job_id(job->id);
  rec.mutable_state()->set_state(state);
  rec.mutable_state()->set_message(why);
  NOCTUA_RETURN_IF_ERROR(Persist(std::move(rec)));
  if (job->round_active) {
    job->round_active = false;
    round_store_.CloseScope(ScopeName(job->id, job->round));
  }
  job->members.clear();
  for (auto& [id, w] : workers_) {
    if (w.job_id == job->id) {
      w.state = WorkerState::kIdle;
      w.rank = -1;
    }
  }
  AddEvent(job, v1::JobEvent::STATE,
           why.empty() ? fmt::format("job {}", StateName(state))
                       : fmt::format("job {}: {}", StateName(state), why));
  return Status::Ok();
}

Status JobStore::FailJob(Job* job, const std::string& why) {
  return SetTerminal(job, v1::JOB_FAILED, why);
}

void JobStore::EndRound(Job* job, const std::string& why, const std::string& culprit) {
  if (!job->round_active) return;
  job->round_active = false;
  round_store_.CloseScope(ScopeName(job->id, job->round));
  const TimePoint now = Now();
  for (const std::string& id : job->members) {
    auto it = workers_.find(id);
    if (it == workers_.end() || id == culprit) continue;
    it->second.state = WorkerState::kRejoining;
    it->second.rank = -1;
    it->second.rejoin_by =
        now + Seconds(job->spec.heartbeat_timeout_s() + job->spec.rendezvous_grace_s());
  }
  job->members.clear();
  job->expect_known = true;
  job->min_reached_at.reset();
  if (!Terminal(job->state)) job->state = v1::JOB_PENDING;
  AddEvent(job, v1::JobEvent::MEMBERSHIP, fmt::format("round {} ended: {}", job->round, why));
}

void JobStore::RejectRestore(Job* job, const Worker& reporter, int64_t step,
                             const std::string& why) {
  // Members trust each other (they share the token): one member's report is enough, and
  // each report removes one commit, so a worker that cannot read anything intact sends the
  // job back to its initial state at worst, never into a loop.
  if (job->committed.empty() || job->committed.back().global_step() != step) return;
  v1::JournalRecord rec;
  rec.set_job_id(job->id);
  v1::RejectedCheckpoint* bad = rec.mutable_rejected();
  *bad->mutable_checkpoint() = job->committed.back();
  bad->set_reason(why.substr(0, 1024));
  bad->set_reported_by(reporter.name);
  bad->set_time(WallNow());
  const std::string path = job->committed.back().path();
  if (Status s = Persist(std::move(rec)); !s.ok()) {
    spdlog::error("{}: cannot set aside checkpoint step {}: {}", job->id, step, s.ToString());
    return;
  }
  const std::string next = job->committed.empty()
                               ? std::string("the initial state")
                               : fmt::format("step {}", job->committed.back().global_step());
  spdlog::warn("{}: checkpoint step {} ({}) set aside, {} could not load it: {}; the next round "
               "restores {}", job->id, step, path, reporter.name, why, next);
  AddEvent(job, v1::JobEvent::CHECKPOINT,
           fmt::format("checkpoint step {} set aside ({} could not load it: {}); the next round "
                       "restores {}", step, reporter.name, why, next));
}

void JobStore::MaybeFormRound(Job* job) {
  if (Terminal(job->state) || job->round_active || shutting_down_) return;
  const TimePoint now = Now();
  std::vector<Worker*> waiting;
  bool rejoin_pending = false;
  for (auto& [id, w] : workers_) {
    if (w.job_id != job->id) continue;
    if (w.state == WorkerState::kWaiting) waiting.push_back(&w);
    if (w.state == WorkerState::kRejoining && now < w.rejoin_by) rejoin_pending = true;
  }
  std::sort(waiting.begin(), waiting.end(),
            [](const Worker* a, const Worker* b) { return a->join_seq < b->join_seq; });
  const size_t min_w = static_cast<size_t>(job->spec.min_workers());
  const size_t max_w = static_cast<size_t>(job->spec.max_workers());
  if (waiting.size() < min_w) {
    job->min_reached_at.reset();
    if (!job->short_since) job->short_since = now;
    if (job->spec.max_wait_s() > 0 && now - *job->short_since > Seconds(job->spec.max_wait_s())) {
      (void)FailJob(job, fmt::format("only {} of min_workers {} available for {} s",
                                     waiting.size(), min_w, job->spec.max_wait_s()));
    }
    return;
  }
  job->short_since.reset();
  bool form = waiting.size() >= max_w;
  if (!form && !rejoin_pending) {
    if (job->expect_known) {
      form = true;
    } else {
      if (!job->min_reached_at) job->min_reached_at = now;
      form = now - *job->min_reached_at >= Seconds(job->spec.rendezvous_grace_s());
    }
  }
  if (!form) return;
  // The rounds that begin a stage are the plan's, not failures: max_rounds counts the others.
  const int stages_done =
      job->committed.empty() ? 0 : job->plan.StagesDone(job->committed.back().global_step());
  if (job->rounds_started >= job->spec.max_rounds() + stages_done) {
    (void)FailJob(job, fmt::format("would need more than max_rounds ({}) rounds",
                                   job->spec.max_rounds()));
    return;
  }
  if (waiting.size() > max_w) waiting.resize(max_w);

  v1::JournalRecord rec;
  rec.set_job_id(job->id);
  auto* rs = rec.mutable_round_started();
  rs->set_round(job->round + 1);
  for (size_t r = 0; r < waiting.size(); ++r) {
    v1::Member* m = rs->add_members();
    m->set_worker_id(waiting[r]->id);
    m->set_name(waiting[r]->name);
    m->set_rank(static_cast<int32_t>(r));
    m->set_host(waiting[r]->host);
  }
  rs->set_restore_global_step(job->committed.empty() ? -1 : job->committed.back().global_step());
  if (Status s = Persist(std::move(rec)); !s.ok()) {
    spdlog::error("{}: cannot start a round: {}", job->id, s.ToString());
    return;
  }
  job->round_active = true;
  job->state = v1::JOB_RUNNING;
  job->expect_known = false;
  job->min_reached_at.reset();
  job->members.clear();
  std::string names;
  for (size_t r = 0; r < waiting.size(); ++r) {
    waiting[r]->state = WorkerState::kMember;
    waiting[r]->rank = static_cast<int>(r);
    waiting[r]->deadline = now + Seconds(job->spec.heartbeat_timeout_s());
    job->members.push_back(waiting[r]->id);
    names += (r ? ", " : "") + waiting[r]->name;
  }
  if (job->committed.empty()) {
    job->restore_epoch = job->restore_step_in_epoch = 0;
    job->global_step = job->epoch = job->step_in_epoch = 0;
  } else {
    const v1::CheckpointRef& c = job->committed.back();
    job->restore_epoch = c.epoch();
    job->restore_step_in_epoch = c.step_in_epoch();
    job->global_step = c.global_step();
    job->epoch = c.epoch();
    job->step_in_epoch = c.step_in_epoch();
  }
  job->rate_window.clear();
  round_store_.OpenScope(ScopeName(job->id, job->round));
  AddEvent(job, v1::JobEvent::MEMBERSHIP,
           fmt::format("round {} started with {} worker{} ({}) from {}", job->round,
                       waiting.size(), waiting.size() == 1 ? "" : "s", names,
                       job->committed.empty()
                           ? std::string("the initial state")
                           : fmt::format("checkpoint step {}", job->committed.back().global_step())));
}

JobStore::Job* JobStore::PickJobFor(const Worker& w) {
  if (!w.job_id.empty()) {
    auto it = jobs_.find(w.job_id);
    if (it != jobs_.end() && !Terminal(it->second->state)) return it->second.get();
  }
  for (const std::string& id : job_order_) {
    Job* job = jobs_[id].get();
    if (Terminal(job->state)) continue;
    int serving = 0;
    for (const auto& [wid, other] : workers_) {
      if (other.job_id == id && other.state != WorkerState::kIdle) ++serving;
    }
    if (serving < job->spec.max_workers()) return job;
  }
  return nullptr;
}

StatusOr<std::pair<JobStore::Job*, JobStore::Worker*>> JobStore::CheckMember(
    const v1::WorkerScope& scope) {
  auto wit = workers_.find(scope.worker_id());
  if (wit == workers_.end()) {
    return AbortedError(fmt::format(
        "unknown worker '{}' (the coordinator may have restarted): join again", scope.worker_id()));
  }
  NOCTUA_RETURN_IF_ERROR(CheckKey(wit->second, scope.member_key()));
  auto jit = jobs_.find(scope.job_id());
  if (jit == jobs_.end()) return NotFoundError("no job " + scope.job_id());
  Job* job = jit->second.get();
  Worker* w = &wit->second;
  if (Terminal(job->state)) {
    return FailedPreconditionError(
        fmt::format("job {} is {}", job->id, StateName(job->state)));
  }
  if (w->job_id != job->id || !job->round_active || scope.round() != job->round ||
      w->state != WorkerState::kMember) {
    return AbortedError(fmt::format("stale round {} for job {} (current round {}{}): join again",
                                    scope.round(), job->id, job->round,
                                    job->round_active ? "" : ", not running"));
  }
  w->deadline = Now() + Seconds(job->spec.heartbeat_timeout_s());
  return std::make_pair(job, w);
}

void JobStore::FillAssigned(const Job& job, const Worker& w, v1::JoinResponse* out) const {
  out->set_outcome(v1::JoinResponse::ASSIGNED);
  out->set_worker_id(w.id);
  out->set_member_key(w.key);
  out->set_job_id(job.id);
  *out->mutable_spec() = job.spec;
  out->set_round(job.round);
  out->set_rank(w.rank);
  out->set_world_size(static_cast<int32_t>(job.members.size()));
  for (const std::string& id : job.members) {
    const Worker& m = workers_.at(id);
    v1::Member* mm = out->add_members();
    mm->set_worker_id(m.id);
    mm->set_name(m.name);
    mm->set_rank(m.rank);
    mm->set_host(m.host);
  }
  if (!job.committed.empty()) *out->mutable_restore() = job.committed.back();
  out->set_steps_per_epoch(job.plan.schedule.steps_per_epoch());
  out->set_heartbeat_interval_s(std::max(0.05, job.spec.heartbeat_timeout_s() / 5));
  out->set_store_prefix(ScopeName(job.id, job.round));
  out->set_job_state(job.state);
}

const std::vector<int64_t>& JobStore::Permutation(Job* job, int64_t epoch) {
  auto it = job->permutations.find(epoch);
  if (it != job->permutations.end()) return it->second;
  while (job->permutations.size() >= 2) job->permutations.erase(job->permutations.begin());
  return job->permutations[epoch] =
             EpochPermutation(job->plan.schedule.num_samples, job->plan.seed,
                              epoch % job->plan.epochs_per_stage);
}

// ---- Jobs service -------------------------------------------------------------------------

StatusOr<v1::JobStatus> JobStore::Submit(const v1::JobSpec& spec) {
  JobPlan plan;
  NOCTUA_ASSIGN_OR_RETURN(v1::JobSpec effective, ValidateJobSpec(spec, &plan));
  NOCTUA_RETURN_IF_ERROR(CheckJobPaths(effective, options_.roots));
  std::lock_guard<std::mutex> lock(mu_);
  if (shutting_down_) return UnavailableError("coordinator is shutting down");
  const std::string id = fmt::format("job-{:06d}", next_job_number_);
  v1::JournalRecord rec;
  rec.set_job_id(id);
  *rec.mutable_submitted() = effective;
  NOCTUA_RETURN_IF_ERROR(Persist(std::move(rec)));
  Job* job = jobs_[id].get();
  AddEvent(job, v1::JobEvent::STATE,
           fmt::format("submitted: model {}, {} pairs, {} epochs of {} steps, {}..{} workers",
                       effective.model(), effective.num_samples(), plan.schedule.epochs,
                       plan.schedule.steps_per_epoch(), effective.min_workers(),
                       effective.max_workers()));
  MaybeFormRound(job);
  return StatusOf(*job);
}

StatusOr<v1::JobStatus> JobStore::Get(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return NotFoundError("no job " + job_id);
  return StatusOf(*it->second);
}

std::vector<v1::JobStatus> JobStore::List(bool include_finished) {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<v1::JobStatus> out;
  for (const std::string& id : job_order_) {
    const Job& job = *jobs_[id];
    if (!include_finished && Terminal(job.state)) continue;
    out.push_back(StatusOf(job));
    // A megabyte of config_json a job would let a few dozen jobs overflow one reply for
    // every client: the list leaves the JSON fields out, Get has them.
    out.back().mutable_spec()->clear_config_json();
    out.back().mutable_spec()->clear_model_options();
  }
  return out;
}

StatusOr<v1::JobStatus> JobStore::Cancel(const std::string& job_id, const std::string& reason) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return NotFoundError("no job " + job_id);
  Job* job = it->second.get();
  if (Terminal(job->state)) {
    return FailedPreconditionError(
        fmt::format("job {} is already {}", job_id, StateName(job->state)));
  }
  NOCTUA_RETURN_IF_ERROR(
      SetTerminal(job, v1::JOB_CANCELLED, reason.empty() ? "cancelled by a client" : reason));
  return StatusOf(*job);
}

StatusOr<std::vector<v1::JobEvent>> JobStore::WatchNext(const std::string& job_id,
                                                        uint64_t* cursor,
                                                        std::chrono::milliseconds wait,
                                                        const CancelCheck& cancelled) {
  std::unique_lock<std::mutex> lock(mu_);
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return NotFoundError("no job " + job_id);
  Job* job = it->second.get();
  std::vector<v1::JobEvent> out;
  if (*cursor == 0) {
    v1::JobEvent e;
    e.set_kind(v1::JobEvent::SNAPSHOT);
    *e.mutable_status() = StatusOf(*job);
    out.push_back(std::move(e));
    *cursor = job->next_event - 1;
    return out;
  }
  const auto deadline = std::chrono::steady_clock::now() + std::min(wait, kMaxCallWait);
  while (true) {
    if (shutting_down_) return UnavailableError("coordinator is shutting down");
    bool progress = false;
    for (const Event& ev : job->events) {
      if (ev.seq <= *cursor) continue;
      *cursor = ev.seq;
      if (ev.kind == v1::JobEvent::PROGRESS) {
        progress = true;
        continue;
      }
      v1::JobEvent e;
      e.set_kind(ev.kind);
      e.set_text(ev.text);
      out.push_back(std::move(e));
    }
    if (progress) {
      v1::JobEvent e;
      e.set_kind(v1::JobEvent::PROGRESS);
      out.push_back(std::move(e));
    }
    if (!out.empty()) {
      const v1::JobStatus st = StatusOf(*job);
      for (v1::JobEvent& e : out) *e.mutable_status() = st;
      return out;
    }
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) return out;
    if (cancelled && cancelled()) return CancelledError("watch cancelled");
    cv_.wait_for(lock, std::min<std::chrono::steady_clock::duration>(deadline - now, kWaitSlice));
  }
}

// ---- Workers service ----------------------------------------------------------------------

StatusOr<v1::JoinResponse> JobStore::Join(const v1::JoinRequest& req,
                                          std::chrono::milliseconds wait,
                                          const CancelCheck& cancelled) {
  if (!req.worker_id().empty() && !ValidWorkerId(req.worker_id())) {
    return InvalidArgumentError("worker_id: 1-64 letters, digits, '-', '_', '.', ':'");
  }
  std::unique_lock<std::mutex> lock(mu_);
  if (shutting_down_) return UnavailableError("coordinator is shutting down");
  // The id is the coordinator's to give: a known one only to the caller holding its key. An
  // id it does not know (it restarted, or forgot a dead worker) is taken back with a new key.
  std::string id = req.worker_id();
  if (auto known = workers_.find(id); !id.empty() && known != workers_.end()) {
    NOCTUA_RETURN_IF_ERROR(CheckKey(known->second, req.member_key()));
  } else if (id.empty()) {
    id = NewWorkerId();
  }
  Worker& w = workers_[id];
  if (w.key.empty()) {
    StatusOr<std::string> key = GenerateToken();
    if (!key.ok()) {
      workers_.erase(id);
      return key.status().WithContext("member key");
    }
    w.key = *key;
  }
  w.id = id;
  w.name = req.name().empty() ? id : req.name().substr(0, 128);
  w.host = req.host();
  w.device = req.device();

  // A member that abandoned its round ends it for everyone. A member asking again without
  // abandoning it (the round formed between two of its Join calls) just gets its assignment.
  if (w.state == WorkerState::kMember && !w.job_id.empty()) {
    Job* old = jobs_.at(w.job_id).get();
    if (old->round_active && req.failed_round() == old->round) {
      if (req.unloadable_restore_step() > 0) {
        RejectRestore(old, w, req.unloadable_restore_step(), req.reason());
      }
      EndRound(old,
               fmt::format("{} (rank {}) abandoned it: {}", w.name, w.rank,
                           req.reason().empty() ? "no reason given" : req.reason()),
               "");
    } else if (old->round_active && (req.job_id().empty() || req.job_id() == old->id)) {
      w.deadline = Now() + Seconds(old->spec.heartbeat_timeout_s());
      v1::JoinResponse resp;
      FillAssigned(*old, w, &resp);
      return resp;
    }
  }

  v1::JoinResponse resp;
  resp.set_worker_id(id);
  resp.set_member_key(w.key);
  Job* job = nullptr;
  if (!req.job_id().empty()) {
    auto it = jobs_.find(req.job_id());
    if (it == jobs_.end()) {
      workers_.erase(id);
      return NotFoundError("no job " + req.job_id());
    }
    job = it->second.get();
    if (w.job_id != job->id) {
      w.job_id = job->id;
      w.join_seq = 0;
      w.state = WorkerState::kIdle;
    }
  } else {
    job = PickJobFor(w);
    if (!job) {
      w.job_id.clear();
      w.state = WorkerState::kIdle;
      w.deadline = Now() + Seconds(10);
      resp.set_outcome(v1::JoinResponse::NO_JOB);
      return resp;
    }
    if (w.job_id != job->id) {
      w.job_id = job->id;
      w.join_seq = 0;
      w.state = WorkerState::kIdle;
    }
  }
  resp.set_job_id(job->id);
  if (Terminal(job->state)) {
    w.state = WorkerState::kIdle;
    w.deadline = Now() + Seconds(job->spec.heartbeat_timeout_s());
    resp.set_outcome(v1::JoinResponse::JOB_FINISHED);
    resp.set_job_state(job->state);
    return resp;
  }
  if (w.join_seq == 0) w.join_seq = next_join_seq_++;
  const bool was_waiting = w.state == WorkerState::kWaiting;
  w.state = WorkerState::kWaiting;
  w.deadline = Now() + Seconds(job->spec.heartbeat_timeout_s());
  if (!was_waiting) {
    AddEvent(job, v1::JobEvent::MEMBERSHIP, fmt::format("{} is waiting for a round", w.name));
  }
  MaybeFormRound(job);

  const auto until = std::chrono::steady_clock::now() + std::min(wait, kMaxCallWait);
  while (true) {
    auto wit = workers_.find(id);
    if (wit == workers_.end()) {  // forgotten meanwhile (declared dead): let it join again
      resp.set_outcome(v1::JoinResponse::WAIT);
      return resp;
    }
    Worker& me = wit->second;
    Job* mine = jobs_.at(me.job_id).get();
    if (Terminal(mine->state)) {
      resp.set_outcome(v1::JoinResponse::JOB_FINISHED);
      resp.set_job_state(mine->state);
      return resp;
    }
    if (me.state == WorkerState::kMember && mine->round_active) {
      FillAssigned(*mine, me, &resp);
      return resp;
    }
    if (shutting_down_) return UnavailableError("coordinator is shutting down");
    const auto now = std::chrono::steady_clock::now();
    if (now >= until) {
      resp.set_outcome(v1::JoinResponse::WAIT);
      resp.set_job_state(mine->state);
      return resp;
    }
    if (cancelled && cancelled()) return CancelledError("join cancelled");
    me.deadline = Now() + Seconds(mine->spec.heartbeat_timeout_s());
    cv_.wait_for(lock, std::min<std::chrono::steady_clock::duration>(until - now, kWaitSlice));
  }
}

StatusOr<v1::HeartbeatResponse> JobStore::Heartbeat(const v1::HeartbeatRequest& req) {
  std::lock_guard<std::mutex> lock(mu_);
  const v1::WorkerScope& scope = req.scope();
  auto wit = workers_.find(scope.worker_id());
  if (wit == workers_.end()) {
    return AbortedError(fmt::format(
        "unknown worker '{}' (the coordinator may have restarted): join again", scope.worker_id()));
  }
  NOCTUA_RETURN_IF_ERROR(CheckKey(wit->second, scope.member_key()));
  auto jit = jobs_.find(scope.job_id());
  if (jit == jobs_.end()) return NotFoundError("no job " + scope.job_id());
  Job* job = jit->second.get();
  Worker& w = wit->second;
  w.deadline = Now() + Seconds(job->spec.heartbeat_timeout_s());
  w.last_step = req.global_step();
  v1::HeartbeatResponse resp;
  resp.set_job_state(job->state);
  resp.set_round(job->round);
  if (Terminal(job->state) || scope.round() == 0) return resp;
  if (w.job_id != job->id || !job->round_active || scope.round() != job->round ||
      w.state != WorkerState::kMember) {
    return AbortedError(fmt::format("stale round {} for job {} (current round {}{}): join again",
                                    scope.round(), job->id, job->round,
                                    job->round_active ? "" : ", not running"));
  }
  return resp;
}

StatusOr<v1::Assignment> JobStore::GetAssignment(const v1::GetAssignmentRequest& req) {
  std::lock_guard<std::mutex> lock(mu_);
  NOCTUA_ASSIGN_OR_RETURN(auto jw, CheckMember(req.scope()));
  auto [job, w] = jw;
  const TrainSchedule& sched = job->plan.schedule;
  const int64_t epoch = req.epoch();
  if (epoch < job->restore_epoch || epoch >= sched.epochs) {
    return OutOfRangeError(fmt::format("epoch {}: this round trains epochs {} .. {}", epoch,
                                       job->restore_epoch, sched.epochs - 1));
  }
  const int64_t first = epoch == job->restore_epoch ? job->restore_step_in_epoch : 0;
  const std::vector<int64_t>& perm = Permutation(job, epoch);
  v1::Assignment a;
  a.set_epoch(epoch);
  a.set_first_step(first);
  a.set_steps_per_epoch(sched.steps_per_epoch());
  const int world = static_cast<int>(job->members.size());
  for (int64_t s = first; s < sched.steps_per_epoch(); ++s) {
    v1::StepShard* shard = a.add_steps();
    shard->set_step(s);
    shard->set_global_count(sched.StepCount(s));
    for (int64_t id : StepShardIds(perm, sched, s, world, w->rank)) shard->add_sample_ids(id);
  }
  return a;
}

StatusOr<v1::ProgressAck> JobStore::ReportProgress(const v1::ProgressReport& req) {
  std::lock_guard<std::mutex> lock(mu_);
  NOCTUA_ASSIGN_OR_RETURN(auto jw, CheckMember(req.scope()));
  auto [job, w] = jw;
  job->epoch = req.epoch();
  job->step_in_epoch = req.step_in_epoch();
  job->global_step = req.global_step();
  job->losses.clear();
  for (const auto& [k, v] : req.losses()) job->losses[k] = v;
  job->pairs_done += req.pairs();
  job->rate_window.emplace_back(WallNow(), job->pairs_done);
  while (job->rate_window.size() > kRateWindow) job->rate_window.pop_front();
  w->last_step = req.global_step();
  AddEvent(job, v1::JobEvent::PROGRESS, "");
  v1::ProgressAck ack;
  ack.set_job_state(job->state);
  return ack;
}

StatusOr<v1::CommitCheckpointResponse> JobStore::Commit(const v1::CommitCheckpointRequest& req) {
  v1::CheckpointRef ref = req.checkpoint();
  {
    std::lock_guard<std::mutex> lock(mu_);
    NOCTUA_ASSIGN_OR_RETURN(auto jw, CheckMember(req.scope()));
    auto [job, w] = jw;
    if (w->rank != 0) {
      return FailedPreconditionError(
          fmt::format("only rank 0 commits checkpoints (the caller is rank {})", w->rank));
    }
    const std::string prefix = job->spec.checkpoint_dir() + "/" + job->id + "/";
    if (ref.path().compare(0, prefix.size(), prefix) != 0 ||
        ref.path().find("/../") != std::string::npos || ref.path().size() == prefix.size()) {
      return InvalidArgumentError(
          fmt::format("checkpoint.path: must be a file under {}", prefix));
    }
    const TrainSchedule& sched = job->plan.schedule;
    const int64_t gs = ref.global_step();
    if (!job->committed.empty()) {
      const v1::CheckpointRef& last = job->committed.back();
      if (gs == last.global_step() && ref.path() == last.path()) {
        return v1::CommitCheckpointResponse();  // a retried commit that already happened
      }
      if (gs <= last.global_step()) {
        return FailedPreconditionError(fmt::format(
            "checkpoint.global_step: {} is not after the committed step {}", gs, last.global_step()));
      }
    }
    if (gs < 1 || gs > sched.total_steps()) {
      return InvalidArgumentError(fmt::format("checkpoint.global_step: {} is outside 1 .. {}", gs,
                                              sched.total_steps()));
    }
    if (ref.step_in_epoch() < 0 || ref.step_in_epoch() >= sched.steps_per_epoch() ||
        ref.epoch() * sched.steps_per_epoch() + ref.step_in_epoch() != gs) {
      return InvalidArgumentError(fmt::format(
          "checkpoint.epoch/step_in_epoch ({}, {}) do not match global_step {} ({} steps per epoch)",
          ref.epoch(), ref.step_in_epoch(), gs, sched.steps_per_epoch()));
    }
    if (req.final() != (gs == sched.total_steps())) {
      return InvalidArgumentError(
          req.final() ? fmt::format("final: step {} is not the last step ({})", gs, sched.total_steps())
                      : std::string("final: the last step's checkpoint must be marked final"));
    }
  }
  // File checks outside the lock: they may read a large file.
  if (options_.verify != CheckpointVerification::kNone) {
    struct stat st {};
    if (::stat(ref.path().c_str(), &st) != 0) {
      return NotFoundError(fmt::format("checkpoint.path: {} does not exist", ref.path()));
    }
    if (st.st_size != ref.size_bytes()) {
      return DataLossError(fmt::format("checkpoint.size_bytes: {} says {}, the file has {}",
                                       ref.path(), ref.size_bytes(), st.st_size));
    }
    if (options_.verify == CheckpointVerification::kCrc32) {
      NOCTUA_ASSIGN_OR_RETURN(uint32_t crc, FileCrc32(ref.path()));
      if (crc != ref.crc32()) {
        return DataLossError(fmt::format("checkpoint.crc32: {} does not match the file", ref.path()));
      }
    }
  }
  std::lock_guard<std::mutex> lock(mu_);
  NOCTUA_ASSIGN_OR_RETURN(auto jw, CheckMember(req.scope()));  // the round may have ended
  Job* job = jw.first;
  ref.set_round(job->round);
  ref.set_commit_time(WallNow());
  v1::JournalRecord rec;
  rec.set_job_id(job->id);
  *rec.mutable_committed() = ref;
  NOCTUA_RETURN_IF_ERROR(Persist(std::move(rec)));
  v1::CommitCheckpointResponse resp;
  for (const std::string& p : released_) resp.add_release_paths(p);
  AddEvent(job, v1::JobEvent::CHECKPOINT,
           fmt::format("checkpoint at step {} (epoch {}) committed", ref.global_step(), ref.epoch()));
  if (req.final()) {
    NOCTUA_RETURN_IF_ERROR(SetTerminal(job, v1::JOB_SUCCEEDED, ""));
    return resp;
  }
  // A stage's last checkpoint ends the round: the next stage builds other networks from it
  // (a fresh optimiser), which every member must start together.
  if (ref.global_step() % job->plan.stage_steps() == 0) {
    const int done = job->plan.StagesDone(ref.global_step());
    EndRound(job,
             fmt::format("stage {} of {} done at step {}; stage {} starts from its checkpoint",
                         done, job->plan.num_stages, ref.global_step(), done + 1),
             "");
    resp.set_round_ended(true);
    MaybeFormRound(job);
    return resp;
  }
  int waiting = 0;
  for (const auto& [id, other] : workers_) {
    if (other.job_id == job->id && other.state == WorkerState::kWaiting) ++waiting;
  }
  if (waiting > 0 && static_cast<int>(job->members.size()) < job->spec.max_workers()) {
    EndRound(job,
             fmt::format("{} waiting worker{} join at the checkpoint of step {}", waiting,
                         waiting == 1 ? "" : "s", ref.global_step()),
             "");
    resp.set_round_ended(true);
    MaybeFormRound(job);
  }
  return resp;
}

Status JobStore::Leave(const v1::LeaveRequest& req) {
  std::lock_guard<std::mutex> lock(mu_);
  auto wit = workers_.find(req.scope().worker_id());
  if (wit == workers_.end()) return Status::Ok();  // already forgotten
  NOCTUA_RETURN_IF_ERROR(CheckKey(wit->second, req.scope().member_key()));
  Worker w = wit->second;
  Job* job = nullptr;
  if (!w.job_id.empty()) job = jobs_.at(w.job_id).get();
  const std::string reason = req.reason().empty() ? "no reason given" : req.reason();
  if (job && !Terminal(job->state) && req.job_unrunnable()) {
    ForgetWorker(w.id);
    return FailJob(job, fmt::format("{} cannot run it: {}", w.name, reason));
  }
  if (job && w.state == WorkerState::kMember && job->round_active &&
      req.scope().round() == job->round) {
    EndRound(job, fmt::format("{} (rank {}) left: {}", w.name, w.rank, reason), w.id);
  } else if (job && !Terminal(job->state)) {
    AddEvent(job, v1::JobEvent::MEMBERSHIP, fmt::format("{} left: {}", w.name, reason));
  }
  ForgetWorker(w.id);
  if (job) MaybeFormRound(job);
  return Status::Ok();
}

StatusOr<std::string> JobStore::StoreScope(const v1::WorkerScope& scope) {
  std::lock_guard<std::mutex> lock(mu_);
  NOCTUA_ASSIGN_OR_RETURN(auto jw, CheckMember(scope));
  return ScopeName(jw.first->id, jw.first->round);
}

void JobStore::Tick() {
  std::lock_guard<std::mutex> lock(mu_);
  if (shutting_down_) return;
  const TimePoint now = Now();
  std::vector<std::string> dead;
  for (auto& [id, w] : workers_) {
    if (now > w.deadline) dead.push_back(id);
  }
  for (const std::string& id : dead) {
    Worker& w = workers_.at(id);
    Job* job = w.job_id.empty() ? nullptr : jobs_.at(w.job_id).get();
    if (job && w.state == WorkerState::kMember && job->round_active) {
      EndRound(job,
               fmt::format("{} (rank {}) missed its heartbeat deadline ({} s)", w.name, w.rank,
                           job->spec.heartbeat_timeout_s()),
               id);
    } else if (job && !Terminal(job->state) && w.state != WorkerState::kIdle) {
      AddEvent(job, v1::JobEvent::MEMBERSHIP, fmt::format("{} stopped answering", w.name));
    }
    ForgetWorker(id);
  }
  for (auto& [id, w] : workers_) {
    if (w.state == WorkerState::kRejoining && now >= w.rejoin_by) {
      w.state = WorkerState::kIdle;
      Job* job = jobs_.at(w.job_id).get();
      AddEvent(job, v1::JobEvent::MEMBERSHIP,
               fmt::format("{} did not come back to the rendezvous in time", w.name));
    }
  }
  for (const std::string& id : job_order_) MaybeFormRound(jobs_[id].get());
}

void JobStore::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    shutting_down_ = true;
  }
  cv_.notify_all();
  round_store_.CloseAll();
}

}  // namespace noctua
