#include "core/features/classical_localizer.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <opencv2/features2d.hpp>

#include "core/features/classical_stereo.h"
#include "core/features/integral_image.h"
#include "core/features/surf.h"

namespace noctua {
namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

ClassicalFeatures FromOpenCv(const std::vector<cv::KeyPoint>& keypoints, cv::Mat descriptors,
                             bool binary) {
  ClassicalFeatures f;
  f.points.reserve(keypoints.size());
  for (const cv::KeyPoint& k : keypoints) {
    f.points.emplace_back(k.pt.x, k.pt.y);
    f.sizes.push_back(k.size);
    f.angles.push_back(k.angle * kDegToRad);
  }
  f.descriptors = std::move(descriptors);
  f.binary = binary;
  return f;
}

Status CheckFrame(const ClassicalStereoFrame& frame, const char* name) {
  if (frame.left.empty() || frame.right.empty() || frame.left.size() != frame.right.size()) {
    return InvalidArgumentError(
        fmt::format("{}: left and right images must be non-empty and of one size", name));
  }
  if (!frame.disparity.empty() &&
      (frame.disparity.type() != CV_32FC1 || frame.disparity.size() != frame.left.size())) {
    return InvalidArgumentError(
        fmt::format("{}: disparity must be CV_32FC1 of the images' size", name));
  }
  return Status::Ok();
}

// The disparity at the pixel nearest to p (clamped into the image).
double SampleNearest(const cv::Mat& disparity, const Eigen::Vector2d& p) {
  const int x = std::clamp(static_cast<int>(std::lround(p.x())), 0, disparity.cols - 1);
  const int y = std::clamp(static_cast<int>(std::lround(p.y())), 0, disparity.rows - 1);
  return disparity.at<float>(y, x);
}

// Keeps the keypoints with a valid disparity; returns their 3D points.
std::vector<Eigen::Vector3d> KeepWithDepth(const cv::Mat& disparity, const StereoCamera& camera,
                                           ClassicalFeatures* f) {
  ClassicalFeatures kept;
  kept.binary = f->binary;
  std::vector<Eigen::Vector3d> points;
  std::vector<int> rows;
  for (size_t i = 0; i < f->size(); ++i) {
    const double d = SampleNearest(disparity, f->points[i]);
    if (!camera.IsValidDisparity(d)) continue;
    points.push_back(camera.BackProject(f->points[i].x(), f->points[i].y(), d));
    kept.points.push_back(f->points[i]);
    kept.sizes.push_back(f->sizes[i]);
    kept.angles.push_back(f->angles[i]);
    if (!f->classes.empty()) kept.classes.push_back(f->classes[i]);
    rows.push_back(static_cast<int>(i));
  }
  kept.descriptors.create(static_cast<int>(rows.size()), f->descriptors.cols,
                          f->descriptors.type());
  for (size_t k = 0; k < rows.size(); ++k) {
    f->descriptors.row(rows[k]).copyTo(kept.descriptors.row(static_cast<int>(k)));
  }
  *f = std::move(kept);
  return points;
}

}  // namespace

std::string_view ClassicalMethodName(ClassicalMethod method) {
  switch (method) {
    case ClassicalMethod::kSurf:
      return "surf";
    case ClassicalMethod::kSift:
      return "sift";
    case ClassicalMethod::kOrb:
      return "orb";
  }
  return "unknown";
}

StatusOr<ClassicalMethod> ParseClassicalMethod(std::string_view name) {
  for (ClassicalMethod m :
       {ClassicalMethod::kSurf, ClassicalMethod::kSift, ClassicalMethod::kOrb}) {
    if (name == ClassicalMethodName(m)) return m;
  }
  return InvalidArgumentError(
      fmt::format("unknown classical method '{}' (expected surf, sift or orb)", name));
}

StatusOr<ClassicalFeatures> ExtractClassicalFeatures(const cv::Mat& image, ClassicalMethod method,
                                                     const ClassicalOptions& options) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  if (method == ClassicalMethod::kSurf) {
    NOCTUA_ASSIGN_OR_RETURN(SurfFeatures surf, DetectAndDescribeSurf(image, options.surf));
    ClassicalFeatures f;
    for (const SurfKeypoint& k : surf.keypoints) {
      f.points.emplace_back(k.x, k.y);
      f.sizes.push_back(k.size);
      f.angles.push_back(k.angle);
      f.classes.push_back(k.laplacian);
    }
    f.descriptors = std::move(surf.descriptors);
    return f;
  }
  NOCTUA_ASSIGN_OR_RETURN(cv::Mat grey, ToGrey8(image));
  try {
    std::vector<cv::KeyPoint> keypoints;
    cv::Mat descriptors;
    if (method == ClassicalMethod::kSift) {
      const SiftOptions& o = options.sift;
      cv::Ptr<cv::SIFT> sift = cv::SIFT::create(o.max_features, o.octave_layers,
                                                o.contrast_threshold, o.edge_threshold, o.sigma);
      sift->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
      if (descriptors.empty()) descriptors.create(0, 128, CV_32F);
      return FromOpenCv(keypoints, descriptors, /*binary=*/false);
    }
    const OrbOptions& o = options.orb;
    cv::Ptr<cv::ORB> orb =
        cv::ORB::create(o.max_features, static_cast<float>(o.scale_factor), o.levels,
                        o.edge_threshold, 0, 2, cv::ORB::HARRIS_SCORE, 31, o.fast_threshold);
    orb->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
    if (descriptors.empty()) descriptors.create(0, 32, CV_8U);
    return FromOpenCv(keypoints, descriptors, /*binary=*/true);
  } catch (const cv::Exception& e) {
    return InternalError(fmt::format("{}: OpenCV: {}", ClassicalMethodName(method), e.what()));
  }
}

StatusOr<std::vector<FeatureMatch>> MatchClassicalFeatures(const ClassicalFeatures& query,
                                                           const ClassicalFeatures& train,
                                                           const ClassicalOptions& options) {
  if (query.binary != train.binary) {
    return InvalidArgumentError("matching: binary and float descriptors cannot be matched");
  }
  if (query.binary)
    return RatioTestMatchHamming(query.descriptors, train.descriptors, options.ratio);
  if (options.surf_laplacian_check && !query.classes.empty() && !train.classes.empty()) {
    return RatioTestMatch(query.descriptors, train.descriptors, options.ratio, query.classes,
                          train.classes);
  }
  return RatioTestMatch(query.descriptors, train.descriptors, options.ratio);
}

StatusOr<ClassicalLocalization> LocalizeClassical(const ClassicalStereoFrame& source,
                                                  const ClassicalStereoFrame& target,
                                                  const StereoCamera& camera,
                                                  ClassicalMethod method,
                                                  const ClassicalOptions& options,
                                                  const RansacOptions& ransac) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  NOCTUA_RETURN_IF_ERROR(ransac.Validate());
  NOCTUA_RETURN_IF_ERROR(CheckFrame(source, "source"));
  NOCTUA_RETURN_IF_ERROR(CheckFrame(target, "target"));

  using Clock = std::chrono::steady_clock;
  auto t = Clock::now();
  auto lap = [&t](double* ms) {
    const auto now = Clock::now();
    *ms += std::chrono::duration<double, std::milli>(now - t).count();
    t = now;
  };
  cv::Mat source_disparity = source.disparity;
  cv::Mat target_disparity = target.disparity;
  if (source_disparity.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(source_disparity,
                            ComputeClassicalDisparity(source.left, source.right, options.sgbm));
  }
  if (target_disparity.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(target_disparity,
                            ComputeClassicalDisparity(target.left, target.right, options.sgbm));
  }

  NOCTUA_ASSIGN_OR_RETURN(ClassicalFeatures fs,
                          ExtractClassicalFeatures(source.left, method, options));
  NOCTUA_ASSIGN_OR_RETURN(ClassicalFeatures ft,
                          ExtractClassicalFeatures(target.left, method, options));
  ClassicalLocalization result;
  result.source_keypoints = static_cast<int>(fs.size());
  result.target_keypoints = static_cast<int>(ft.size());
  const std::vector<Eigen::Vector3d> ps = KeepWithDepth(source_disparity, camera, &fs);
  const std::vector<Eigen::Vector3d> pt = KeepWithDepth(target_disparity, camera, &ft);
  result.source_with_depth = static_cast<int>(fs.size());
  result.target_with_depth = static_cast<int>(ft.size());
  lap(&result.features_ms);

  NOCTUA_ASSIGN_OR_RETURN(std::vector<FeatureMatch> matches,
                          MatchClassicalFeatures(fs, ft, options));
  result.candidates = static_cast<int>(matches.size());
  const Eigen::Index n = static_cast<Eigen::Index>(matches.size());
  Eigen::Matrix3Xd P(3, n), Q(3, n);
  for (Eigen::Index k = 0; k < n; ++k) {
    const FeatureMatch& m = matches[static_cast<size_t>(k)];
    P.col(k) = ps[static_cast<size_t>(m.query)];
    Q.col(k) = pt[static_cast<size_t>(m.train)];
    result.source_points.push_back(fs.points[static_cast<size_t>(m.query)]);
    result.target_points.push_back(ft.points[static_cast<size_t>(m.train)]);
  }
  lap(&result.matching_ms);
  NOCTUA_ASSIGN_OR_RETURN(RansacResult r, RunRansac(P, Q, Eigen::VectorXd::Ones(n), ransac,
                                                      &camera.calibration()));
  result.SetFromRansac(std::move(r));
  lap(&result.ransac_ms);
  return result;
}

}  // namespace noctua
