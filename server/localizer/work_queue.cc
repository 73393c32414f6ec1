#include "server/localizer/work_queue.h"

#include <algorithm>

namespace noctua {

WorkQueue::WorkQueue(int workers, int capacity)
    : num_workers_(std::max(1, workers)), capacity_(std::max(0, capacity)) {
  threads_.reserve(static_cast<size_t>(num_workers_));
  for (int i = 0; i < num_workers_; ++i) threads_.emplace_back([this] { WorkerLoop(); });
}

WorkQueue::~WorkQueue() { Stop(); }

bool WorkQueue::TrySubmit(std::vector<Job> jobs) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return false;
    // Idle workers take queued jobs at once: only the rest would wait.
    const int64_t idle = num_workers_ - running_;
    const int64_t would_wait = static_cast<int64_t>(jobs_.size() + jobs.size()) - idle;
    // A batch too large ever to fit is taken whole when nothing waits, else it could never run.
    const bool never_fits = static_cast<int64_t>(jobs.size()) > capacity_ + num_workers_;
    if (would_wait > capacity_ && !(never_fits && jobs_.empty())) return false;
    for (Job& j : jobs) jobs_.push_back(std::move(j));
  }
  if (jobs.size() == 1) {
    cv_.notify_one();
  } else {
    cv_.notify_all();
  }
  return true;
}

bool WorkQueue::TrySubmit(Job job) {
  std::vector<Job> one;
  one.push_back(std::move(job));
  return TrySubmit(std::move(one));
}

void WorkQueue::Stop() {
  std::lock_guard<std::mutex> stop_lock(stop_mu_);
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  for (std::thread& t : threads_) {
    if (t.joinable()) t.join();
  }
}

int WorkQueue::queued() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(jobs_.size());
}

int WorkQueue::running() const {
  std::lock_guard<std::mutex> lock(mu_);
  return running_;
}

void WorkQueue::WorkerLoop() {
  for (;;) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [this] { return stopping_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // stopping, and everything queued has been taken
      job = std::move(jobs_.front());
      jobs_.pop_front();
      ++running_;
    }
    job();
    std::lock_guard<std::mutex> lock(mu_);
    --running_;
  }
}

}  // namespace noctua
