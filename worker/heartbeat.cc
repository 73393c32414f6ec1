#include "worker/heartbeat.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace noctua {

HeartbeatThread::HeartbeatThread(CoordinatorClient* client, double unreachable_after_s)
    : client_(client), unreachable_after_s_(unreachable_after_s) {
  thread_ = std::thread([this] { Loop(); });
}

HeartbeatThread::~HeartbeatThread() { Stop(); }

void HeartbeatThread::SetScope(const v1::WorkerScope& scope, double interval_s) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    scope_ = scope;
    interval_s_ = interval_s > 0 ? interval_s : 1.0;
    ++generation_;
    stale_ = false;
    lost_ = false;
    state_ = v1::JOB_STATE_UNSPECIFIED;
    stale_message_.clear();
  }
  cv_.notify_all();
}

void HeartbeatThread::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

bool HeartbeatThread::job_terminal() const {
  const v1::JobState s = state_;
  return s == v1::JOB_SUCCEEDED || s == v1::JOB_FAILED || s == v1::JOB_CANCELLED;
}

std::string HeartbeatThread::AbandonReason() const {
  if (stale_) {
    std::lock_guard<std::mutex> lock(mu_);
    return "the coordinator ended the round: " + stale_message_;
  }
  if (job_terminal()) return "the job is " + v1::JobState_Name(state_.load());
  if (lost_) {
    return fmt::format("the coordinator has been unreachable for over {} s", unreachable_after_s_);
  }
  return "";
}

void HeartbeatThread::Loop() {
  auto last_ok = std::chrono::steady_clock::now();
  std::unique_lock<std::mutex> lock(mu_);
  uint64_t seen = generation_;
  while (!stop_) {
    if (scope_.worker_id().empty()) {
      cv_.wait(lock, [&] { return stop_ || !scope_.worker_id().empty(); });
      continue;
    }
    if (seen != generation_) {
      seen = generation_;
      last_ok = std::chrono::steady_clock::now();
    }
    v1::HeartbeatRequest req;
    *req.mutable_scope() = scope_;
    req.set_global_step(step_);
    const uint64_t gen = generation_;
    const auto interval = std::chrono::duration_cast<std::chrono::milliseconds>(
        std::chrono::duration<double>(interval_s_));
    lock.unlock();
    StatusOr<v1::HeartbeatResponse> resp =
        client_->Heartbeat(req, std::max(interval * 2, std::chrono::milliseconds(2000)));
    lock.lock();
    if (gen == generation_) {  // ignore answers about a scope we have moved on from
      const auto now = std::chrono::steady_clock::now();
      if (resp.ok()) {
        last_ok = now;
        state_ = resp->job_state();
      } else if (resp.status().code() == StatusCode::kAborted) {
        last_ok = now;
        if (!stale_) spdlog::info("heartbeat: {}", resp.status().message());
        stale_message_ = resp.status().message();
        stale_ = true;
      } else {
        spdlog::debug("heartbeat failed: {}", resp.status().ToString());
        if (std::chrono::duration<double>(now - last_ok).count() > unreachable_after_s_) lost_ = true;
      }
    }
    // After a failure try again sooner: a restarted coordinator is noticed quickly.
    const auto next = resp.ok() || resp.status().code() == StatusCode::kAborted
                          ? interval
                          : std::min(interval, std::chrono::milliseconds(250));
    cv_.wait_for(lock, next, [&] { return stop_ || gen != generation_; });
  }
}

}  // namespace noctua
