// The model registry noctua-worker uses: the toy model of the tests and benchmarks, and every
// learned method of Table 1 under its registry name ("joint", "featnet", ...), trained by
// core/train's PairTrainingModel.
#include "core/models/method_registry.h"
#include "core/train/pair_training_model.h"
#include "worker/model_registry.h"

namespace noctua {
namespace {

StatusOr<std::unique_ptr<DataParallelModel>> MakeMethodModel(Method method,
                                                             const ModelContext& c) {
  if (c.config == nullptr) return InvalidArgumentError("model: no config");
  PairTrainingModelOptions options;
  NOCTUA_RETURN_IF_ERROR(ParsePairTrainingModelOptions(c.model_options, &options));
  options.data_dir = c.data_path;
  options.device = c.device;
  options.seed = c.seed;
  if (options.data_dir.empty()) {
    return InvalidArgumentError("spec.data_path: the dataset directory is required for " +
                                c.model);
  }
  NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<PairTrainingModel> model,
                          CreatePairTrainingModel(method, *c.config, options));
  return std::unique_ptr<DataParallelModel>(std::move(model));
}

}  // namespace

ModelRegistry DefaultModelRegistry() {
  ModelRegistry registry;
  registry.Register("toy-regression", MakeToyRegressionModel);
  for (const MethodInfo& info : AllMethods()) {
    if (!info.trained()) continue;
    const Method method = info.method;
    registry.Register(std::string(info.name), [method](const ModelContext& c) {
      return MakeMethodModel(method, c);
    });
  }
  return registry;
}

}  // namespace noctua
