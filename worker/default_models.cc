// The model registry noctua-worker uses: the toy model of the tests and benchmarks, and every
// learned method of Table 1 under its registry name ("joint", "featnet", ...), trained by
// core/train's PairTrainingModel.
#include <fmt/format.h>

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
  if (c.num_stages > 1) {
    // The job runs the method's stages itself: each round's stage and its starting point
    // come from the coordinator's schedule, not from the options.
    const MethodInfo& info = GetMethodInfo(method);
    if (c.num_stages != info.num_stages) {
      return InvalidArgumentError(fmt::format("spec.num_stages: {} has {} stage{} (got {})",
                                              info.name, info.num_stages,
                                              info.num_stages == 1 ? "" : "s", c.num_stages));
    }
    if (options.stage != 0 || !options.init_checkpoint.empty() ||
        !options.pretrained_featnet.empty()) {
      return InvalidArgumentError(
          "spec.model_options: stage, init_checkpoint and pretrained_featnet name one stage's "
          "start; a job of spec.num_stages > 1 runs every stage from the first");
    }
    options.stage = c.stage;
    options.init_checkpoint = c.stage_init_checkpoint;
    options.first_epoch = c.stage_first_epoch;
  }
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
