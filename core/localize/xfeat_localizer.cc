#include "core/localize/xfeat_localizer.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <utility>
#include <vector>

#include <ATen/ATen.h>
#include <fmt/format.h>

#include "core/data/sha256.h"
#include "core/localize/lightglue_matching.h"
#include "core/localize/pretrained_features.h"
#include "core/localize/sparse_localizer.h"
#include "core/models/device_name.h"
#include "core/models/lightglue.h"
#include "core/models/tensor_checks.h"
#include "core/models/xfeat.h"
#include "core/util/files.h"

namespace noctua {
namespace {

// LighterGlue and its parameters, when the row matches with it.
struct Glue {
  LightGlue net;
  LightGlueParams params;
  int max_keypoints;
};

class XFeatSparseFeatures final : public SparseFeatures {
 public:
  XFeatSparseFeatures(XFeat net, const XFeatOptions& options, std::optional<Glue> glue)
      : net_(std::move(net)), options_(options), glue_(std::move(glue)) {}
  std::string_view name() const override {
    return glue_.has_value() ? "xfeat-lighterglue" : "xfeat";
  }

  StatusOr<ClassicalFeatures> Extract(const cv::Mat& left) const override {
    NOCTUA_ASSIGN_OR_RETURN(const at::Tensor x,
                            ImageToTensor(left, net_.device(), /*rgb=*/false, "xfeat"));
    return CatchTorchErrors("xfeat", [&]() -> StatusOr<ClassicalFeatures> {
      const int top_k = glue_.has_value() ? std::min(options_.top_k, glue_->max_keypoints)
                                          : options_.top_k;
      NOCTUA_ASSIGN_OR_RETURN(const XFeatKeypoints k,
                              net_.Detect(x, top_k, options_.detection_threshold));
      // Size: one cell of the 1/8 descriptor map.
      return ToClassicalFeatures(k.points, k.descriptors, 64, 8.0, left.cols, left.rows);
    });
  }

  StatusOr<std::vector<FeatureMatch>> Match(const ClassicalFeatures& source,
                                            const ClassicalFeatures& target) const override {
    for (const ClassicalFeatures* f : {&source, &target}) {
      if (f->descriptors.type() != CV_32F || f->descriptors.cols != 64 ||
          !f->descriptors.isContinuous()) {
        return InvalidArgumentError("xfeat: descriptors must be continuous CV_32F rows of 64");
      }
    }
    if (glue_.has_value()) {
      return MatchWithLightGlue(glue_->net, glue_->params, source, target, "xfeat-lighterglue");
    }
    return CatchTorchErrors("xfeat", [&]() -> StatusOr<std::vector<FeatureMatch>> {
      const auto tensor = [&](const cv::Mat& m) {
        return at::from_blob(const_cast<uint8_t*>(m.data), {m.rows, 64}, at::kFloat)
            .to(net_.device());
      };
      std::vector<FeatureMatch> out;
      for (const auto& [i, j] : MutualNearestNeighbours(
               tensor(source.descriptors), tensor(target.descriptors), options_.min_cossim)) {
        const double dot = source.descriptors.row(i).dot(target.descriptors.row(j));
        out.push_back({i, j, std::sqrt(std::max(0.0, 2.0 - 2.0 * dot))});  // L2 of unit vectors
      }
      return out;
    });
  }

 private:
  XFeat net_;
  XFeatOptions options_;
  std::optional<Glue> glue_;
};

}  // namespace

StatusOr<std::unique_ptr<Localizer>> CreateXFeatLocalizer(const XFeatOptions& options,
                                                          const LighterGlueOptions* glue,
                                                          const ClassicalSgbmOptions& sgbm,
                                                          double min_depth, double max_depth,
                                                          const std::string& device) {
  NOCTUA_RETURN_IF_ERROR(options.Validate().WithContext("features"));
  if (glue != nullptr) NOCTUA_RETURN_IF_ERROR(glue->Validate().WithContext("features"));
  NOCTUA_ASSIGN_OR_RETURN(const c10::Device dev, ParseDevice(device));
  const std::string path = options.weights.empty() ? DefaultXFeatWeightsPath() : options.weights;
  NOCTUA_ASSIGN_OR_RETURN(XFeat net, XFeat::Load(path, dev));
  NOCTUA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  std::string version = fmt::format("xfeat@{}", Sha256Hex(bytes).substr(0, 12));
  std::optional<Glue> matcher;
  if (glue != nullptr) {
    const std::string glue_path =
        glue->weights.empty() ? DefaultLighterGlueWeightsPath() : glue->weights;
    NOCTUA_ASSIGN_OR_RETURN(LightGlue lg, LightGlue::Load(glue_path, dev));
    if (lg.architecture().input_dim != 64) {
      return InvalidArgumentError(fmt::format(
          "{}: LightGlue for {}-d descriptors; XFeat's are 64-d", glue_path,
          lg.architecture().input_dim));
    }
    NOCTUA_ASSIGN_OR_RETURN(std::string glue_bytes, ReadFileToString(glue_path));
    version = fmt::format("xfeat-lighterglue@{}+{}", Sha256Hex(bytes).substr(0, 12),
                          Sha256Hex(glue_bytes).substr(0, 12));
    matcher = Glue{std::move(lg),
                   {glue->filter_threshold, glue->width_confidence, glue->depth_confidence},
                   glue->max_keypoints};
  }
  return CreateSparseLocalizer(
      std::make_unique<XFeatSparseFeatures>(std::move(net), options, std::move(matcher)), sgbm,
      min_depth, max_depth, version);
}

}  // namespace noctua
