#include "core/localize/sparse_localizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/features/classical_stereo.h"
#include "core/util/cancellation.h"

namespace noctua {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// A view of an Image as a cv::Mat (no copy; valid while the Image lives).
cv::Mat AsMat(const Image& image) {
  return cv::Mat(image.height(), image.width(), CV_8UC(image.channels()),
                 const_cast<uint8_t*>(image.data()), image.row_bytes());
}

class SparseFrame final : public PreparedFrame {
 public:
  SparseFrame(FrameRole role, int w, int h, const void* owner)
      : role_(role), width_(w), height_(h), owner_(owner) {}
  FrameRole role() const override { return role_; }
  int width() const override { return width_; }
  int height() const override { return height_; }
  size_t memory_bytes() const override {
    return features.descriptors.total() * features.descriptors.elemSize() +
           features.size() * (sizeof(Eigen::Vector2d) + sizeof(Eigen::Vector3d) + 32);
  }
  // The localizer that prepared the frame: features of another front end do not match.
  const void* owner() const { return owner_; }
  StageTimings& mutable_timings() { return timings_; }

  ClassicalFeatures features;
  std::vector<Eigen::Vector3d> points;  // back-projected, per keypoint
  std::vector<uint8_t> has_depth;       // per keypoint
  StereoCalibration calibration;        // of the frame (RANSAC's reprojection metric)

 private:
  FrameRole role_;
  int width_, height_;
  const void* owner_;
};

class SparseLocalizer final : public Localizer {
 public:
  SparseLocalizer(std::unique_ptr<const SparseFeatures> features,
                  const ClassicalSgbmOptions& sgbm, double min_depth, double max_depth,
                  std::string version)
      : features_(std::move(features)),
        sgbm_(sgbm),
        min_depth_(min_depth),
        max_depth_(max_depth),
        version_(std::move(version)) {}

  std::string_view method() const override { return features_->name(); }
  const std::string& model_version() const override { return version_; }
  int size_multiple() const override { return 1; }

  StatusOr<std::shared_ptr<const PreparedFrame>> Prepare(const StereoFrame& frame,
                                                         FrameRole role) const override {
    NOCTUA_RETURN_IF_ERROR(ValidateStereoFrame(
        frame, 1, role == FrameRole::kSource ? "source" : "target"));
    NOCTUA_ASSIGN_OR_RETURN(StereoCamera camera,
                            StereoCamera::Create(frame.calibration, min_depth_, max_depth_));
    auto out = std::make_shared<SparseFrame>(role, frame.left.width(), frame.left.height(), this);
    out->calibration = frame.calibration;
    auto t0 = std::chrono::steady_clock::now();
    NOCTUA_RETURN_IF_ERROR(CheckCancelled("disparity"));
    NOCTUA_ASSIGN_OR_RETURN(cv::Mat disparity,
                            ComputeClassicalDisparity(AsMat(frame.left), AsMat(frame.right),
                                                      sgbm_));
    out->mutable_timings().disparity_ms = MsSince(t0);
    NOCTUA_RETURN_IF_ERROR(CheckCancelled("features"));
    t0 = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(out->features, features_->Extract(AsMat(frame.left)));
    out->points.resize(out->features.size());
    out->has_depth.assign(out->features.size(), 0);
    for (size_t i = 0; i < out->features.size(); ++i) {
      const Eigen::Vector2d& p = out->features.points[i];
      const int x = std::clamp(static_cast<int>(std::lround(p.x())), 0, disparity.cols - 1);
      const int y = std::clamp(static_cast<int>(std::lround(p.y())), 0, disparity.rows - 1);
      const double d = disparity.at<float>(y, x);
      if (!camera.IsValidDisparity(d)) continue;
      out->points[i] = camera.BackProject(p.x(), p.y(), d);
      out->has_depth[i] = 1;
    }
    out->mutable_timings().networks_ms = MsSince(t0);  // feature extraction
    return std::shared_ptr<const PreparedFrame>(std::move(out));
  }

  StatusOr<LocalizationResult> Match(const PreparedFrame& source, const PreparedFrame& target,
                                     const RansacOptions& ransac) const override {
    const auto* s = dynamic_cast<const SparseFrame*>(&source);
    const auto* t = dynamic_cast<const SparseFrame*>(&target);
    if (!s || !t || s->owner() != this || t->owner() != this) {
      return InvalidArgumentError(
          fmt::format("{}: frames were prepared by another localizer", method()));
    }
    if (s->role() != FrameRole::kSource || t->role() != FrameRole::kTarget) {
      return InvalidArgumentError("frames passed with the wrong roles (source, target)");
    }
    LocalizationResult result;
    result.method = std::string(method());
    result.model_version = version_;
    result.timings += s->timings();
    result.timings += t->timings();
    NOCTUA_RETURN_IF_ERROR(CheckCancelled("matching"));
    auto t0 = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(std::vector<FeatureMatch> matches,
                            features_->Match(s->features, t->features));
    std::vector<int> kept;
    for (int i = 0; i < static_cast<int>(matches.size()); ++i) {
      if (s->has_depth[static_cast<size_t>(matches[static_cast<size_t>(i)].query)] &&
          t->has_depth[static_cast<size_t>(matches[static_cast<size_t>(i)].train)]) {
        kept.push_back(i);
      }
    }
    const int n = static_cast<int>(kept.size());
    Eigen::Matrix3Xd P(3, n), Q(3, n);
    for (int k = 0; k < n; ++k) {
      const FeatureMatch& m = matches[static_cast<size_t>(kept[static_cast<size_t>(k)])];
      P.col(k) = s->points[static_cast<size_t>(m.query)];
      Q.col(k) = t->points[static_cast<size_t>(m.train)];
      result.source_points.push_back(s->features.points[static_cast<size_t>(m.query)]);
      result.target_points.push_back(t->features.points[static_cast<size_t>(m.train)]);
    }
    result.timings.matching_ms = MsSince(t0);
    t0 = std::chrono::steady_clock::now();
    NOCTUA_ASSIGN_OR_RETURN(RansacResult r, RunRansac(P, Q, Eigen::VectorXd::Ones(n), ransac,
                                                      &t->calibration));
    result.timings.ransac_ms = MsSince(t0);
    result.SetFromRansac(std::move(r));
    return result;
  }

 private:
  std::unique_ptr<const SparseFeatures> features_;
  ClassicalSgbmOptions sgbm_;
  double min_depth_, max_depth_;
  std::string version_;
};

}  // namespace

StatusOr<std::unique_ptr<Localizer>> CreateSparseLocalizer(
    std::unique_ptr<const SparseFeatures> features, const ClassicalSgbmOptions& sgbm,
    double min_depth, double max_depth, std::string model_version) {
  NOCTUA_RETURN_IF_ERROR(sgbm.Validate().WithContext("features.classical.sgbm"));
  return std::unique_ptr<Localizer>(std::make_unique<SparseLocalizer>(
      std::move(features), sgbm, min_depth, max_depth, std::move(model_version)));
}

}  // namespace noctua
