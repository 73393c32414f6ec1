#include "core/localize/aliked_localizer.h"

#include <utility>

#include <ATen/ATen.h>

#include "core/localize/lightglue_matching.h"
#include "core/localize/pretrained_features.h"
#include "core/localize/sparse_localizer.h"
#include "core/models/aliked.h"
#include "core/models/device_name.h"
#include "core/models/lightglue.h"
#include "core/models/tensor_checks.h"

namespace noctua {
namespace {

class AlikedSparseFeatures final : public SparseFeatures {
 public:
  AlikedSparseFeatures(Aliked net, const AlikedOptions& options, LightGlue glue,
                       const AlikedLightGlueOptions& glue_options)
      : net_(std::move(net)),
        detect_{options.max_keypoints, options.nms_radius, options.detection_threshold,
                options.min_long_side},
        glue_(std::move(glue)),
        params_{glue_options.filter_threshold, glue_options.width_confidence,
                glue_options.depth_confidence} {}
  std::string_view name() const override { return "aliked-lightglue"; }

  StatusOr<ClassicalFeatures> Extract(const cv::Mat& left) const override {
    NOCTUA_ASSIGN_OR_RETURN(const at::Tensor x,
                            ImageToTensor(left, net_.device(), /*rgb=*/true, "aliked"));
    return CatchTorchErrors("aliked", [&]() -> StatusOr<ClassicalFeatures> {
      NOCTUA_ASSIGN_OR_RETURN(const AlikedKeypoints k, net_.Detect(x, detect_));
      // ALIKED has no scale: its NMS window is the keypoint's size.
      return ToClassicalFeatures(k.points, k.descriptors, Aliked::kDescriptorDim,
                                 2 * detect_.nms_radius + 1, left.cols, left.rows);
    });
  }

  StatusOr<std::vector<FeatureMatch>> Match(const ClassicalFeatures& source,
                                            const ClassicalFeatures& target) const override {
    return MatchWithLightGlue(glue_, params_, source, target, "aliked-lightglue");
  }

 private:
  Aliked net_;
  AlikedDetectParams detect_;
  LightGlue glue_;
  LightGlueParams params_;
};

}  // namespace

StatusOr<std::unique_ptr<Localizer>> CreateAlikedLocalizer(const AlikedOptions& options,
                                                           const AlikedLightGlueOptions& glue,
                                                           const ClassicalSgbmOptions& sgbm,
                                                           double min_depth, double max_depth,
                                                           const std::string& device) {
  NOCTUA_RETURN_IF_ERROR(options.Validate().WithContext("features"));
  NOCTUA_RETURN_IF_ERROR(glue.Validate().WithContext("features"));
  NOCTUA_ASSIGN_OR_RETURN(const c10::Device dev, ParseDevice(device));
  const std::string path =
      options.weights.empty() ? DefaultAlikedWeightsPath() : options.weights;
  const std::string glue_path =
      glue.weights.empty() ? DefaultAlikedLightGlueWeightsPath() : glue.weights;
  NOCTUA_ASSIGN_OR_RETURN(Aliked net, Aliked::Load(path, dev));
  NOCTUA_ASSIGN_OR_RETURN(RowLightGlue lg, LoadRowLightGlue("aliked-lightglue", "ALIKED",
                                                            Aliked::kDescriptorDim, path,
                                                            glue_path, dev));
  return CreateSparseLocalizer(
      std::make_unique<AlikedSparseFeatures>(std::move(net), options, std::move(lg.glue), glue),
      sgbm, min_depth, max_depth, lg.version);
}

}  // namespace noctua
