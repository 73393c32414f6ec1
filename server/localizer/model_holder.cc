#include "server/localizer/model_holder.h"

#include <exception>

#include <fmt/format.h>

namespace noctua {

Status ModelHolder::Load(const LocalizerSpec& spec) {
  std::lock_guard<std::mutex> load_lock(load_mu_);
  StatusOr<std::unique_ptr<Localizer>> built = InternalError("not built");
  try {
    built = factory_(spec);
  } catch (const std::exception& e) {  // a factory is not supposed to throw; be safe anyway
    built = InternalError(fmt::format("loading {}: {}", spec.method, e.what()));
  }
  if (!built.ok()) return built.status();
  if (*built == nullptr) return InternalError(fmt::format("loading {}: no localizer", spec.method));
  auto model = std::make_shared<LoadedModel>();
  model->localizer = std::shared_ptr<const Localizer>(std::move(*built));
  model->spec = spec;
  if (batching_.max_batch > 1) {
    model->batcher = std::make_shared<MatchBatcher>(model->localizer.get(), batching_);
  }
  std::lock_guard<std::mutex> lock(mu_);
  model->generation = ++generation_;
  current_ = std::move(model);
  return Status::Ok();
}

StatusOr<LocalizationResult> LoadedModel::Match(const PreparedFrame& source,
                                                const PreparedFrame& target,
                                                const RansacOptions& ransac) const {
  if (batcher) return batcher->Match(source, target, ransac);
  return localizer->Match(source, target, ransac);
}

std::shared_ptr<const LoadedModel> ModelHolder::Current() const {
  std::lock_guard<std::mutex> lock(mu_);
  return current_;
}

}  // namespace noctua
