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
#include "core/util/status.h"

namespace noctua {

struct LoadedModel {
  std::shared_ptr<const Localizer> localizer;
  LocalizerSpec spec;
  uint64_t generation = 0;  // 1 for the first model, +1 per successful load
};

class ModelHolder {
 public:
  using Factory = std::function<StatusOr<std::unique_ptr<Localizer>>(const LocalizerSpec&)>;

  explicit ModelHolder(Factory factory) : factory_(std::move(factory)) {}

  // Builds a localizer for `spec` and swaps it in. On error nothing changes.
  Status Load(const LocalizerSpec& spec);
  // Null until the first successful Load.
  std::shared_ptr<const LoadedModel> Current() const;

 private:
  Factory factory_;
  std::mutex load_mu_;  // one load at a time (building may take seconds)
  mutable std::mutex mu_;
  std::shared_ptr<const LoadedModel> current_;
  uint64_t generation_ = 0;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_MODEL_HOLDER_H_
