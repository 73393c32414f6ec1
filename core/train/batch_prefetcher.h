// Reads training micro-batches ahead of the training thread (DataParallelModel::Prefetch), so
// that decoding PNGs and SGBM overlap the forward and backward passes instead of preceding
// them (docs/training.md, "The training loop").
//
// Hint(ids) queues a read; one background thread runs the queued reads in order, one at a time
// (the reader need not be reentrant). Take(ids) returns the oldest queued read when it is for
// `ids`, waiting for it if it is still running; for any other ids it drops every queued read
// (waiting for the one in progress) and reads `ids` on the caller's thread. A wrong or missing
// hint therefore costs time, never a wrong batch, and a failed read reaches the caller of Take
// as its Status. At most `max_queued` reads are queued: further hints are ignored.
//
// Thread-safety: one thread calls Hint and Take; the destructor waits for the read in progress.
#ifndef NOCTUA_CORE_TRAIN_BATCH_PREFETCHER_H_
#define NOCTUA_CORE_TRAIN_BATCH_PREFETCHER_H_

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "core/data/loader.h"
#include "core/util/status.h"

namespace noctua {

class BatchPrefetcher {
 public:
  using ReadFn = std::function<StatusOr<PairBatch>(const std::vector<size_t>&)>;

  explicit BatchPrefetcher(ReadFn read, size_t max_queued = 2);
  ~BatchPrefetcher();
  BatchPrefetcher(const BatchPrefetcher&) = delete;
  BatchPrefetcher& operator=(const BatchPrefetcher&) = delete;

  void Hint(std::vector<size_t> indices);
  StatusOr<PairBatch> Take(const std::vector<size_t>& indices);

  // Reads Take served from the queue, and reads it had to do itself (for tests and benches).
  int64_t served_from_queue() const { return served_; }
  int64_t read_on_caller() const { return missed_; }

 private:
  struct Slot {
    uint64_t id = 0;
    std::vector<size_t> indices;
    bool started = false;
    bool done = false;  // then `status`, and `batch` if it is OK, hold the read's outcome
    Status status;
    PairBatch batch;
  };

  void Run();
  StatusOr<PairBatch> ReadCatching(const std::vector<size_t>& indices);

  const ReadFn read_;
  const size_t max_queued_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Slot> queue_;  // guarded by mu_
  uint64_t next_id_ = 0;    // guarded by mu_
  bool busy_ = false;       // the background thread is inside read_; guarded by mu_
  bool stop_ = false;       // guarded by mu_
  int64_t served_ = 0, missed_ = 0;  // the consumer thread's
  std::thread thread_;      // last: started once every member above exists
};

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_BATCH_PREFETCHER_H_
