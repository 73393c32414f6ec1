#include "core/localize/disk_localizer.h"

#include <cstring>
#include <utility>

#include <ATen/ATen.h>
#include <fmt/format.h>

#include "core/data/sha256.h"
#include "core/localize/lightglue_matching.h"
#include "core/localize/sparse_localizer.h"
#include "core/models/device_name.h"
#include "core/models/disk.h"
#include "core/models/lightglue.h"
#include "core/models/tensor_checks.h"
#include "core/util/files.h"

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
    if (left.depth() != CV_8U || (left.channels() != 1 && left.channels() != 3)) {
      return InvalidArgumentError("disk: expected an 8-bit grey or RGB image");
    }
    return CatchTorchErrors("disk", [&]() -> StatusOr<ClassicalFeatures> {
      const cv::Mat image = left.isContinuous() ? left : left.clone();
      // H x W x C bytes -> 1 x 3 x H x W in [0, 1]; grey is repeated into three channels, as
      // the package does.
      at::Tensor x = at::from_blob(const_cast<uint8_t*>(image.ptr<uint8_t>()),
                                   {1, image.rows, image.cols, image.channels()}, at::kByte)
                         .permute({0, 3, 1, 2})
                         .to(net_.device(), at::kFloat)
                         .div_(255.0);
      if (x.size(1) == 1) x = x.expand({1, 3, x.size(2), x.size(3)});
      NOCTUA_ASSIGN_OR_RETURN(DiskKeypoints k, net_.Detect(x, detect_));
      const at::Tensor points = k.points.cpu().contiguous();
      const at::Tensor desc = k.descriptors.cpu().contiguous();
      const int n = static_cast<int>(points.size(0));
      ClassicalFeatures f;
      f.image_width = image.cols;
      f.image_height = image.rows;
      const float* p = points.data_ptr<float>();
      for (int i = 0; i < n; ++i) {
        f.points.emplace_back(p[2 * i], p[2 * i + 1]);
        f.sizes.push_back(detect_.window);  // DISK has no scale: its suppression window
        f.angles.push_back(0.0);
      }
      f.descriptors = cv::Mat(n, Disk::kDescriptorDim, CV_32F);
      if (n > 0) {
        std::memcpy(f.descriptors.data, desc.data_ptr<float>(),
                    sizeof(float) * n * Disk::kDescriptorDim);
      }
      return f;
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
  NOCTUA_ASSIGN_OR_RETURN(LightGlue lg, LightGlue::Load(glue_path, dev));
  if (lg.architecture().input_dim != Disk::kDescriptorDim) {
    return InvalidArgumentError(fmt::format("{}: LightGlue for {}-d descriptors; DISK's are {}-d",
                                            glue_path, lg.architecture().input_dim,
                                            Disk::kDescriptorDim));
  }
  NOCTUA_ASSIGN_OR_RETURN(const std::string bytes, ReadFileToString(path));
  NOCTUA_ASSIGN_OR_RETURN(const std::string glue_bytes, ReadFileToString(glue_path));
  const std::string version = fmt::format("disk-lightglue@{}+{}", Sha256Hex(bytes).substr(0, 12),
                                          Sha256Hex(glue_bytes).substr(0, 12));
  return CreateSparseLocalizer(
      std::make_unique<DiskSparseFeatures>(std::move(net), options, std::move(lg), glue), sgbm,
      min_depth, max_depth, version);
}

}  // namespace noctua
