#include "core/localize/disk_localizer.h"

#include <utility>

#include <ATen/ATen.h>

#include "core/localize/lightglue_matching.h"
#include "core/localize/pretrained_features.h"
#include "core/localize/sparse_localizer.h"
#include "core/models/device_name.h"
#include "core/models/disk.h"
#include "core/models/lightglue.h"
#include "core/models/tensor_checks.h"

namespace noctua {
namespace {

class DiskSparseFeatures final : public SparseFeatures {
 public:
  DiskSparseFeatures(Disk net, const DiskOptions& options, LightGlue glue,
                     const DiskLightGlueOptions& glue_options)
      : net_(std::move(net)),
        detect_{options.max_keypoints, options.nms_window, options.detection_threshold},
        glue_(std::move(glue)),
        params_{glue_options.filter_threshold, glue_options.width_confidence,
                glue_options.depth_confidence} {}
  std::string_view name() const override { return "disk-lightglue"; }

  StatusOr<ClassicalFeatures> Extract(const cv::Mat& left) const override {
    NOCTUA_ASSIGN_OR_RETURN(const at::Tensor x,
                            ImageToTensor(left, net_.device(), /*rgb=*/true, "disk"));
    return CatchTorchErrors("disk", [&]() -> StatusOr<ClassicalFeatures> {
      NOCTUA_ASSIGN_OR_RETURN(const DiskKeypoints k, net_.Detect(x, detect_));
      // DISK has no scale: its suppression window is the keypoint's size.
      return ToClassicalFeatures(k.points, k.descriptors, Disk::kDescriptorDim, detect_.window,
                                 left.cols, left.rows);
    });
  }

  StatusOr<std::vector<FeatureMatch>> Match(const ClassicalFeatures& source,
                                            const ClassicalFeatures& target) const override {
    return MatchWithLightGlue(glue_, params_, source, target, "disk-lightglue");
  }

 private:
  Disk net_;
  DiskDetectParams detect_;
  LightGlue glue_;
  LightGlueParams params_;
};

}  // namespace

StatusOr<std::unique_ptr<Localizer>> CreateDiskLocalizer(const DiskOptions& options,
                                                         const DiskLightGlueOptions& glue,
                                                         const ClassicalSgbmOptions& sgbm,
                                                         double min_depth, double max_depth,
                                                         const std::string& device) {
  NOCTUA_RETURN_IF_ERROR(options.Validate().WithContext("features"));
  NOCTUA_RETURN_IF_ERROR(glue.Validate().WithContext("features"));
  NOCTUA_ASSIGN_OR_RETURN(const c10::Device dev, ParseDevice(device));
  const std::string path = options.weights.empty() ? DefaultDiskWeightsPath() : options.weights;
  const std::string glue_path =
      glue.weights.empty() ? DefaultDiskLightGlueWeightsPath() : glue.weights;
  NOCTUA_ASSIGN_OR_RETURN(Disk net, Disk::Load(path, dev));
  NOCTUA_ASSIGN_OR_RETURN(RowLightGlue lg, LoadRowLightGlue("disk-lightglue", "DISK",
                                                            Disk::kDescriptorDim, path,
                                                            glue_path, dev));
  return CreateSparseLocalizer(
      std::make_unique<DiskSparseFeatures>(std::move(net), options, std::move(lg.glue), glue), sgbm,
      min_depth, max_depth, lg.version);
}

}  // namespace noctua
