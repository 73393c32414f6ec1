#include "worker/model_registry.h"

#include <fmt/format.h>

#include "core/util/json_fields.h"
#include "worker/toy_regression.h"

namespace noctua {

void ModelRegistry::Register(const std::string& name, ModelFactory factory) {
  factories_[name] = std::move(factory);
}

StatusOr<std::unique_ptr<DataParallelModel>> ModelRegistry::Create(const ModelContext& context) const {
  auto it = factories_.find(context.model);
  if (it == factories_.end()) {
    std::string known;
    for (const auto& [name, f] : factories_) known += (known.empty() ? "" : ", ") + name;
    return NotFoundError("spec.model: this worker has no model '" + context.model +
                         "' (it has: " + known + ")");
  }
  return it->second(context);
}

std::vector<std::string> ModelRegistry::names() const {
  std::vector<std::string> out;
  for (const auto& [name, f] : factories_) out.push_back(name);
  return out;
}

StatusOr<std::unique_ptr<DataParallelModel>> MakeToyRegressionModel(const ModelContext& context) {
  if (context.num_stages > 1) {
    return InvalidArgumentError(fmt::format(
        "spec.num_stages: toy-regression has one stage (got {})", context.num_stages));
  }
  ToyRegressionOptions options;
  if (!context.model_options.empty()) {
    NOCTUA_RETURN_IF_ERROR(ReadJsonFields(context.model_options, "spec.model_options", &options));
  }
  NOCTUA_RETURN_IF_ERROR(options.Validate().WithContext("spec.model_options"));
  const TrainOptions& train = context.config->train;
  NOCTUA_ASSIGN_OR_RETURN(
      std::unique_ptr<ToyRegressionModel> model,
      ToyRegressionModel::Create(options, train.learning_rate, train.grad_clip_norm, context.seed,
                                 context.device));
  return std::unique_ptr<DataParallelModel>(std::move(model));
}

}  // namespace noctua
