#include "core/config/config.h"

#include "core/util/files.h"
#include "core/util/json_fields.h"

namespace noctua {

Status NoctuaConfig::Validate() const {
  NOCTUA_RETURN_IF_ERROR(camera.Validate().WithContext("camera"));
  NOCTUA_RETURN_IF_ERROR(ransac.Validate());
  NOCTUA_RETURN_IF_ERROR(train.Validate());
  NOCTUA_RETURN_IF_ERROR(data.Validate());
  NOCTUA_RETURN_IF_ERROR(synth.Validate());
  NOCTUA_RETURN_IF_ERROR(features.Validate());
  NOCTUA_RETURN_IF_ERROR(models.Validate());
  NOCTUA_RETURN_IF_ERROR(inference.Validate());
  return Status::Ok();
}

void NoctuaConfig::VisitFields(FieldVisitor& v) {
  v.Nested("camera", camera, "stereo camera intrinsics, depth range and mounting");
  v.Nested("ransac", ransac, "inference-time outlier rejection");
  v.Nested("train", train, "losses, optimiser and schedule");
  v.Nested("data", data, "dataset, pair protocol, SGBM disparity and loader");
  v.Nested("synth", synth, "the day/night world renderer (noctua synth)");
  v.Nested("models", models, "network architecture and loss-form choices");
  v.Nested("features", features, "classical features (SURF, SIFT, ORB) and dense SURF maps");
  v.Nested("inference", inference, "learned localization: disparity source, precision, caching");
}

StatusOr<NoctuaConfig> ParseConfig(const std::string& json_text, const std::string& origin) {
  NoctuaConfig config;
  NOCTUA_RETURN_IF_ERROR(ReadJsonFields(json_text, origin, &config));
  NOCTUA_RETURN_IF_ERROR(config.Validate().WithContext(origin));
  return config;
}

StatusOr<NoctuaConfig> LoadConfig(const std::string& path,
                                  const std::vector<std::string>& overrides) {
  NoctuaConfig config;
  if (!path.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
    NOCTUA_RETURN_IF_ERROR(ReadJsonFields(text, path, &config));
  }
  for (const std::string& o : overrides) NOCTUA_RETURN_IF_ERROR(ApplyOverride(o, &config));
  NOCTUA_RETURN_IF_ERROR(config.Validate().WithContext(path.empty() ? "config" : path));
  return config;
}

}  // namespace noctua
