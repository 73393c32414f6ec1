#include <fmt/format.h>

#include "core/config/config.h"
#include "core/localize/aliked_localizer.h"
#include "core/localize/classical_localizer.h"
#include "core/localize/disk_localizer.h"
#include "core/localize/learned_localizer.h"
#include "core/localize/localizer.h"
#include "core/localize/xfeat_localizer.h"
#include "core/models/method_registry.h"

namespace noctua {

StatusOr<std::unique_ptr<Localizer>> CreateLocalizer(const LocalizerSpec& spec,
                                                     const NoctuaConfig& config) {
  NOCTUA_ASSIGN_OR_RETURN(Method method, ParseMethod(spec.method));
  const MethodInfo& info = GetMethodInfo(method);
  switch (info.features) {
    case FeatureSource::kSurf:
      if (info.transform == ImageTransform::kNone) {
        return CreateClassicalLocalizer(ClassicalMethod::kSurf, config.features.classical,
                                        config.camera.min_depth, config.camera.max_depth);
      }
      break;
    case FeatureSource::kSift:
      return CreateClassicalLocalizer(ClassicalMethod::kSift, config.features.classical,
                                      config.camera.min_depth, config.camera.max_depth);
    case FeatureSource::kOrb:
      return CreateClassicalLocalizer(ClassicalMethod::kOrb, config.features.classical,
                                      config.camera.min_depth, config.camera.max_depth);
    case FeatureSource::kXFeat:
      return CreateXFeatLocalizer(config.features.xfeat,
                                  method == Method::kXFeatLighterGlue
                                      ? &config.features.lighterglue
                                      : nullptr,
                                  config.features.classical.sgbm,
                                  config.camera.min_depth, config.camera.max_depth, spec.device);
    case FeatureSource::kDisk:
      return CreateDiskLocalizer(config.features.disk, config.features.disk_lightglue,
                                 config.features.classical.sgbm, config.camera.min_depth,
                                 config.camera.max_depth, spec.device);
    case FeatureSource::kAliked:
      return CreateAlikedLocalizer(config.features.aliked, config.features.aliked_lightglue,
                                   config.features.classical.sgbm, config.camera.min_depth,
                                   config.camera.max_depth, spec.device);
    case FeatureSource::kFeatNet:
      break;
  }
  if (spec.checkpoint.empty()) {
    return InvalidArgumentError(
        fmt::format("method {} is learned: --checkpoint is required", info.name));
  }
  return CreateLearnedLocalizer(spec, config);
}

}  // namespace noctua
