// The classical stereo localization pipeline of the SURF, SIFT and ORB rows:
//   1. keypoints and descriptors on the left image of the source and of the target pair;
//   2. disparity of each pair (given by the caller, or cv::StereoSGBM at the public
//      parameters of docs/data.md, Disparity), sampled at each keypoint by nearest neighbour;
//      keypoints whose disparity is outside the camera's valid range are dropped, the others
//      back-projected with StereoCamera::BackProject;
//   3. source-to-target matching with the ratio test (L2 for SURF and SIFT, Hamming for ORB;
//      SURF additionally requires equal signs of the Laplacian);
//   4. RANSAC (core/geometry/ransac.h) over the matched 3D points, unit weights.
// The result is T_target_source (p_t = T p_s) with the inlier count and an outcome; a pair that
// cannot be localized is an OK status whose outcome says why.
// Thread-safety: pure function; OpenCV's SIFT/ORB objects are created per call.
#ifndef NOCTUA_CORE_FEATURES_CLASSICAL_LOCALIZER_H_
#define NOCTUA_CORE_FEATURES_CLASSICAL_LOCALIZER_H_

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <string_view>
#include <vector>

#include "core/features/feature_matching.h"
#include "core/features/feature_options.h"
#include "core/geometry/frames.h"
#include "core/geometry/pose_estimate.h"
#include "core/geometry/ransac.h"
#include "core/geometry/stereo_camera.h"
#include "core/util/status.h"

namespace noctua {

enum class ClassicalMethod { kSurf, kSift, kOrb };

// "surf", "sift", "orb".
std::string_view ClassicalMethodName(ClassicalMethod method);
// INVALID_ARGUMENT for other names.
StatusOr<ClassicalMethod> ParseClassicalMethod(std::string_view name);

// Keypoints of one image in a method-independent form.
struct ClassicalFeatures {
  std::vector<Eigen::Vector2d> points;  // pixels, (0, 0) = centre of the top-left pixel
  std::vector<double> sizes;            // SURF filter size or OpenCV's keypoint diameter
  std::vector<double> angles;           // radians, image axes
  std::vector<int> classes;             // SURF: sign of the Laplacian; empty for SIFT and ORB
  cv::Mat descriptors;                  // CV_32F rows (SURF, SIFT) or CV_8U rows (ORB)
  bool binary = false;                  // Hamming distance
  int image_width = 0;                  // the image the points lie in (learned matchers read it)
  int image_height = 0;
  size_t size() const { return points.size(); }
};

// Keypoints and descriptors of `image` (8-bit or float [0, 1], grey or RGB).
StatusOr<ClassicalFeatures> ExtractClassicalFeatures(const cv::Mat& image, ClassicalMethod method,
                                                     const ClassicalOptions& options);

// Ratio-test matches between two feature sets of one method (see feature_matching.h).
StatusOr<std::vector<FeatureMatch>> MatchClassicalFeatures(const ClassicalFeatures& query,
                                                           const ClassicalFeatures& train,
                                                           const ClassicalOptions& options);

// A rectified stereo pair. `disparity` is optional: a CV_32FC1 left-reference disparity map of
// the images' size; when empty, ComputeClassicalDisparity fills it in.
struct ClassicalStereoFrame {
  cv::Mat left;
  cv::Mat right;
  cv::Mat disparity;
};

// The pose estimate (candidates: the ratio-test matches, all of them weighted alike) and, as
// diagnostics, the keypoints found and those with a valid depth, and where the time went
// (milliseconds, wall clock).
struct ClassicalLocalization : PoseEstimate {
  int source_keypoints = 0, target_keypoints = 0;
  int source_with_depth = 0, target_with_depth = 0;
  double features_ms = 0;  // SGBM disparity where not given, detection and description
  double matching_ms = 0;  // descriptor matching and back-projection
  double ransac_ms = 0;
};

// Localizes the target pair against the source pair. INVALID_ARGUMENT for malformed inputs
// (empty or differently sized images, a disparity map of the wrong type or size, invalid options).
StatusOr<ClassicalLocalization> LocalizeClassical(const ClassicalStereoFrame& source,
                                                  const ClassicalStereoFrame& target,
                                                  const StereoCamera& camera,
                                                  ClassicalMethod method,
                                                  const ClassicalOptions& options,
                                                  const RansacOptions& ransac);

}  // namespace noctua

#endif  // NOCTUA_CORE_FEATURES_CLASSICAL_LOCALIZER_H_
