// Map keyframes registered with the localizer: each keyframe's decoded stereo pair and its
// PreparedFrame (disparity, transform, features) for the model now serving, bounded by count
// and by bytes, least recently used evicted first.
//
// - Ids are content hashes ("kf-" + 32 hex digits of SHA-256 over sizes, pixels and
//   calibration): registering the same pair again returns the same id.
// - Preparation is single-flight: concurrent requests against one keyframe share one
//   Prepare (the first computes, the others wait for it) and then the same PreparedFrame.
// - After a model swap (hot reload) a keyframe is prepared again, once, for the new model on
//   its next use; requests still running on the old model prepare privately and cache nothing.
// - A lease holds the PreparedFrame by shared_ptr, so eviction never frees one in use.
// Thread-safety: every method may be called concurrently.
#ifndef NOCTUA_SERVER_LOCALIZER_KEYFRAME_CACHE_H_
#define NOCTUA_SERVER_LOCALIZER_KEYFRAME_CACHE_H_

#include <atomic>
#include <cstdint>
#include <future>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/localize/localizer.h"
#include "core/util/status.h"
#include "server/localizer/model_holder.h"

namespace noctua {

class KeyframeCache {
 public:
  // At most `max_entries` (>= 1) keyframes and `max_bytes` (images plus prepared state).
  KeyframeCache(int max_entries, int64_t max_bytes);

  // The content id of a pair.
  static std::string IdOf(const StereoFrame& frame);

  struct Registration {
    std::string id;
    bool already_registered = false;
    int64_t bytes = 0;                // this keyframe's footprint
    std::vector<std::string> evicted;  // ids evicted to make room
  };
  // Adds (or refreshes) `frame` and prepares it as a source for `model`. Errors of Prepare
  // are returned and nothing stays cached; RESOURCE_EXHAUSTED when the keyframe alone is
  // larger than the byte budget.
  StatusOr<Registration> Register(StereoFrame frame, const LoadedModel& model);

  struct Lease {
    std::shared_ptr<const PreparedFrame> prepared;
    bool computed = false;  // this call ran Prepare (false: cached, or shared with another)
    int width = 0, height = 0;
  };
  // The keyframe's PreparedFrame for `model`. NOT_FOUND for an unknown (or evicted) id.
  StatusOr<Lease> Acquire(const std::string& id, const LoadedModel& model);

  // False when the id was not cached.
  bool Erase(const std::string& id);

  int size() const;
  int64_t bytes() const;
  int max_entries() const { return max_entries_; }
  int64_t max_bytes() const { return max_bytes_; }
  uint64_t hits() const { return hits_.load(); }
  uint64_t misses() const { return misses_.load(); }
  uint64_t evictions() const { return evictions_.load(); }

 private:
  using PreparedOr = StatusOr<std::shared_ptr<const PreparedFrame>>;
  struct Entry {
    std::shared_ptr<const StereoFrame> frame;
    int64_t frame_bytes = 0;
    uint64_t generation = 0;                   // the model `prepared` belongs to
    std::shared_future<PreparedOr> prepared;   // valid once a preparation started
    int64_t prepared_bytes = 0;
    std::list<std::string>::iterator lru;
  };

  // Acquire, reporting the ids evicted to make room for the prepared state.
  StatusOr<Lease> AcquireInternal(const std::string& id, const LoadedModel& model,
                                  std::vector<std::string>* evicted);
  // Evicts least recently used entries other than `keep` until within budget. Holds mu_.
  void EvictLocked(const std::string& keep, std::vector<std::string>* evicted);
  void EraseLocked(std::unordered_map<std::string, Entry>::iterator it);

  const int max_entries_;
  const int64_t max_bytes_;
  mutable std::mutex mu_;
  std::unordered_map<std::string, Entry> entries_;
  std::list<std::string> lru_;  // front: most recently used
  int64_t bytes_ = 0;
  std::atomic<uint64_t> hits_{0}, misses_{0}, evictions_{0};
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_KEYFRAME_CACHE_H_
