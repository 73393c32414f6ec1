#include "core/train/batch_prefetcher.h"

#include <exception>
#include <string>
#include <utility>

namespace noctua {

BatchPrefetcher::BatchPrefetcher(ReadFn read, size_t max_queued)
    : read_(std::move(read)), max_queued_(max_queued), thread_([this] { Run(); }) {}

BatchPrefetcher::~BatchPrefetcher() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void BatchPrefetcher::Hint(std::vector<size_t> indices) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (queue_.size() >= max_queued_) return;
    Slot s;
    s.id = next_id_++;
    s.indices = std::move(indices);
    queue_.push_back(std::move(s));
  }
  cv_.notify_all();
}

StatusOr<PairBatch> BatchPrefetcher::Take(const std::vector<size_t>& indices) {
  std::unique_lock<std::mutex> lock(mu_);
  if (!queue_.empty() && queue_.front().indices == indices) {
    // Only this thread pops or pushes, so the front stays where it is while we wait.
    Slot& front = queue_.front();
    cv_.wait(lock, [&front] { return front.done; });
    const Status status = front.status;
    PairBatch batch = std::move(front.batch);
    queue_.pop_front();
    ++served_;
    if (!status.ok()) return status;
    return batch;
  }
  // Not what was hinted: nothing queued will be asked for in this order any more.
  queue_.clear();
  cv_.wait(lock, [this] { return !busy_; });
  lock.unlock();
  ++missed_;
  return ReadCatching(indices);
}

void BatchPrefetcher::Run() {
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    Slot* next = nullptr;
    cv_.wait(lock, [&] {
      next = nullptr;
      for (Slot& s : queue_) {
        if (!s.started) {
          next = &s;
          break;
        }
      }
      return stop_ || next != nullptr;
    });
    if (stop_) return;
    next->started = true;
    const uint64_t id = next->id;
    const std::vector<size_t> indices = next->indices;
    busy_ = true;
    lock.unlock();
    StatusOr<PairBatch> result = ReadCatching(indices);
    lock.lock();
    busy_ = false;
    for (Slot& s : queue_) {  // dropped meanwhile when Take wanted other ids
      if (s.id != id) continue;
      s.done = true;
      s.status = result.status();
      if (result.ok()) s.batch = *std::move(result);
    }
    cv_.notify_all();
  }
}

StatusOr<PairBatch> BatchPrefetcher::ReadCatching(const std::vector<size_t>& indices) {
  try {
    return read_(indices);
  } catch (const std::exception& e) {
    return InternalError(std::string("reading a training batch: ") + e.what());
  }
}

}  // namespace noctua
