#include "server/localizer/keyframe_cache.h"

#include <algorithm>
#include <cstring>
#include <exception>
#include <optional>

#include <fmt/format.h>

#include "core/data/sha256.h"
#include "core/util/cancellation.h"

namespace noctua {
namespace {

void HashImage(const Image& image, Sha256* h) {
  const int32_t shape[3] = {image.width(), image.height(), image.channels()};
  h->Update(shape, sizeof(shape));
  h->Update(image.data(), image.size_bytes());
}

int64_t FrameBytes(const StereoFrame& f) {
  return static_cast<int64_t>(f.left.size_bytes() + f.right.size_bytes() + sizeof(StereoFrame));
}

StatusOr<std::shared_ptr<const PreparedFrame>> PrepareSource(const Localizer& localizer,
                                                             const StereoFrame& frame) {
  try {
    return localizer.Prepare(frame, FrameRole::kSource);
  } catch (const std::exception& e) {  // a Localizer should not throw; never let it escape
    return InternalError(fmt::format("Prepare: {}", e.what()));
  }
}

}  // namespace

KeyframeCache::KeyframeCache(int max_entries, int64_t max_bytes)
    : max_entries_(std::max(1, max_entries)), max_bytes_(std::max<int64_t>(1, max_bytes)) {}

std::string KeyframeCache::IdOf(const StereoFrame& frame) {
  Sha256 h;
  h.Update("noctua-keyframe-v1");
  HashImage(frame.left, &h);
  HashImage(frame.right, &h);
  const double calib[5] = {frame.calibration.fu, frame.calibration.fv, frame.calibration.cu,
                           frame.calibration.cv, frame.calibration.baseline};
  h.Update(calib, sizeof(calib));
  return "kf-" + h.FinishHex().substr(0, 32);
}

StatusOr<KeyframeCache::Registration> KeyframeCache::Register(StereoFrame frame,
                                                              const LoadedModel& model) {
  Registration reg;
  reg.id = IdOf(frame);
  bool inserted = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = entries_.find(reg.id);
    if (it != entries_.end()) {
      reg.already_registered = true;
    } else {
      Entry e;
      e.frame_bytes = FrameBytes(frame);
      e.frame = std::make_shared<const StereoFrame>(std::move(frame));
      lru_.push_front(reg.id);
      e.lru = lru_.begin();
      bytes_ += e.frame_bytes;
      entries_.emplace(reg.id, std::move(e));
      inserted = true;
    }
  }
  StatusOr<Lease> lease = AcquireInternal(reg.id, model, &reg.evicted);
  std::lock_guard<std::mutex> lock(mu_);
  auto it = entries_.find(reg.id);
  if (!lease.ok()) {
    if (inserted && it != entries_.end()) EraseLocked(it);
    return lease.status();
  }
  if (it == entries_.end()) {
    // Evicted by concurrent registrations between preparing and now: the cache is too small
    // for the traffic it gets.
    return ResourceExhaustedError(fmt::format(
        "keyframe: evicted right after registration (cache: {} keyframes, {} bytes)", max_entries_,
        max_bytes_));
  }
  reg.bytes = it->second.frame_bytes + it->second.prepared_bytes;
  if (reg.bytes > max_bytes_) {
    EraseLocked(it);
    return ResourceExhaustedError(fmt::format(
        "keyframe: needs {} bytes, more than the whole keyframe cache ({} bytes, "
        "--max-keyframe-mb)",
        reg.bytes, max_bytes_));
  }
  EvictLocked(reg.id, &reg.evicted);
  return reg;
}

StatusOr<KeyframeCache::Lease> KeyframeCache::Acquire(const std::string& id,
                                                      const LoadedModel& model) {
  std::vector<std::string> evicted;
  return AcquireInternal(id, model, &evicted);
}

StatusOr<KeyframeCache::Lease> KeyframeCache::AcquireInternal(const std::string& id,
                                                              const LoadedModel& model,
                                                              std::vector<std::string>* evicted) {
  Lease lease;
  std::shared_future<PreparedOr> shared;
  std::promise<PreparedOr> promise;
  std::shared_ptr<const StereoFrame> frame;
  enum { kShare, kCompute, kPrivate } mode = kShare;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = entries_.find(id);
    if (it == entries_.end()) return NotFoundError(fmt::format("unknown keyframe '{}'", id));
    Entry& e = it->second;
    lru_.splice(lru_.begin(), lru_, e.lru);
    frame = e.frame;
    lease.width = frame->left.width();
    lease.height = frame->left.height();
    if (e.prepared.valid() && e.generation == model.generation) {
      shared = e.prepared;
    } else if (!e.prepared.valid() || model.generation > e.generation) {
      mode = kCompute;
      shared = promise.get_future().share();
      e.prepared = shared;
      e.generation = model.generation;
      bytes_ -= e.prepared_bytes;
      e.prepared_bytes = 0;
    } else {
      mode = kPrivate;  // an older model than the cached state: do not disturb the cache
    }
  }
  if (mode == kShare) {
    ++hits_;
    PreparedOr prepared = shared.get();
    if (!prepared.ok()) return prepared.status();
    lease.prepared = *prepared;
    return lease;
  }
  ++misses_;
  PreparedOr prepared = [&] {
    // Others may wait for the state this computes, and it is kept: it is not abandoned with
    // the one request that happened to start it (core/util/cancellation.h).
    std::optional<CancellationScope> shared_work;
    if (mode == kCompute) shared_work.emplace(nullptr);
    return PrepareSource(*model.localizer, *frame);
  }();
  lease.computed = true;
  if (mode == kPrivate) {
    if (!prepared.ok()) return prepared.status();
    lease.prepared = *prepared;
    return lease;
  }
  promise.set_value(prepared);
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = entries_.find(id);
    if (it != entries_.end() && it->second.generation == model.generation) {
      Entry& e = it->second;
      if (prepared.ok()) {
        e.prepared_bytes = static_cast<int64_t>((*prepared)->memory_bytes());
        bytes_ += e.prepared_bytes;
        EvictLocked(id, evicted);
      } else {
        e.prepared = {};  // let the next request try again
        e.generation = 0;
      }
    }
  }
  if (!prepared.ok()) return prepared.status();
  lease.prepared = *prepared;
  return lease;
}

bool KeyframeCache::Erase(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = entries_.find(id);
  if (it == entries_.end()) return false;
  EraseLocked(it);
  return true;
}

void KeyframeCache::EraseLocked(std::unordered_map<std::string, Entry>::iterator it) {
  bytes_ -= it->second.frame_bytes + it->second.prepared_bytes;
  lru_.erase(it->second.lru);
  entries_.erase(it);
}

void KeyframeCache::EvictLocked(const std::string& keep, std::vector<std::string>* evicted) {
  auto victim = lru_.end();
  while ((static_cast<int>(entries_.size()) > max_entries_ || bytes_ > max_bytes_) &&
         !lru_.empty()) {
    victim = std::prev(lru_.end());
    if (*victim == keep) {
      if (victim == lru_.begin()) break;  // only `keep` is left
      victim = std::prev(victim);
    }
    const std::string id = *victim;
    EraseLocked(entries_.find(id));
    evicted->push_back(id);
    ++evictions_;
  }
}

int KeyframeCache::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(entries_.size());
}

int64_t KeyframeCache::bytes() const {
  std::lock_guard<std::mutex> lock(mu_);
  return bytes_;
}

}  // namespace noctua
