// The model the localizer serves, swappable while requests run (hot reload).
//
// Current() hands out a shared_ptr snapshot: a request takes one when it starts and keeps it
// to the end, so a reload never changes the model under a running request, and the old model
// is freed when its last request finishes. Load() builds the new localizer completely before
// swapping it in; when that fails (missing, truncated or corrupt checkpoint, unknown method)
// the error is returned and the current model stays.
// Thread-safety: every method may be called concurrently; loads are serialised.
#ifndef NOCTUA_SERVER_LOCALIZER_MODEL_HOLDER_H_
#define NOCTUA_SERVER_LOCALIZER_MODEL_HOLDER_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "core/localize/localizer.h"
#include "core/localize/match_batcher.h"
#include "core/util/status.h"

namespace noctua {

struct LoadedModel {
  std::shared_ptr<const Localizer> localizer;
  LocalizerSpec spec;
  uint64_t generation = 0;  // 1 for the first model, +1 per successful load
  // Gathers concurrent requests' matches into batches; null when batching is off. Declared
  // after `localizer` so that it stops (finishing its queue) before the localizer goes; a
  // copy of the model shares both.
  std::shared_ptr<MatchBatcher> batcher;

  // Match through the batcher when there is one.
  StatusOr<LocalizationResult> Match(const PreparedFrame& source, const PreparedFrame& target,
                                     const RansacOptions& ransac) const;
};

class ModelHolder {
 public:
  using Factory = std::function<StatusOr<std::unique_ptr<Localizer>>(const LocalizerSpec&)>;

  // `batching.max_batch` > 1 gives every loaded model a MatchBatcher.
  explicit ModelHolder(Factory factory, MatchBatcherOptions batching = {1, 0})
      : factory_(std::move(factory)), batching_(batching) {}

  // Builds a localizer for `spec` and swaps it in. On error nothing changes.
  Status Load(const LocalizerSpec& spec);
  // Null until the first successful Load.
  std::shared_ptr<const LoadedModel> Current() const;

 private:
  Factory factory_;
  const MatchBatcherOptions batching_;
  std::mutex load_mu_;  // one load at a time (building may take seconds)
  mutable std::mutex mu_;
  std::shared_ptr<const LoadedModel> current_;
  uint64_t generation_ = 0;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_MODEL_HOLDER_H_
