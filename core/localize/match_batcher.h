// MatchBatcher: gathers Match calls that arrive concurrently on one Localizer into
// Localizer::MatchBatch calls, so that a GPU runs the networks of several LocalizePair
// requests as one batch instead of one after another.
//
// One thread of its own runs the batches. A batch takes what is queued when the previous one
// has finished (up to max_batch pairs under the same RANSAC options), so a lone request waits
// for nothing and requests that arrive while the device is busy ride together; with
// max_wait_us > 0 a batch that is not full also waits that long for more.
//
// Ownership: the Localizer is not owned and must outlive the batcher. The frames passed to
// Match must stay alive until it returns (they do: Match blocks).
// Thread-safety: Match may be called from any number of threads. The destructor finishes the
// queued calls before it returns; no call may start during or after it.
#ifndef NOCTUA_CORE_LOCALIZE_MATCH_BATCHER_H_
#define NOCTUA_CORE_LOCALIZE_MATCH_BATCHER_H_

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <thread>

#include "core/localize/localizer.h"

namespace noctua {

struct MatchBatcherOptions {
  int max_batch = 4;    // pairs per MatchBatch call (>= 1)
  int max_wait_us = 0;  // how long a batch that is not full waits for more (>= 0)
};

class MatchBatcher {
 public:
  MatchBatcher(const Localizer* localizer, MatchBatcherOptions options);
  ~MatchBatcher();
  MatchBatcher(const MatchBatcher&) = delete;
  MatchBatcher& operator=(const MatchBatcher&) = delete;

  // Localizer::Match through a batch; blocks until this pair's result is in.
  StatusOr<LocalizationResult> Match(const PreparedFrame& source, const PreparedFrame& target,
                                     const RansacOptions& ransac);

  struct Stats {
    int64_t batches = 0;  // MatchBatch calls made
    int64_t pairs = 0;    // pairs they matched
    int largest = 0;      // the most pairs in one call
  };
  Stats stats() const;
  // Calls waiting for a batch that has not started yet.
  int queued() const;

 private:
  struct Pending;

  void Run();

  const Localizer* const localizer_;
  const MatchBatcherOptions options_;
  mutable std::mutex mu_;
  std::condition_variable arrived_;
  std::deque<Pending*> queue_;  // guarded by mu_; each entry lives on its caller's stack
  bool stopping_ = false;       // guarded by mu_
  Stats stats_;                 // guarded by mu_
  std::thread thread_;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_LOCALIZE_MATCH_BATCHER_H_
