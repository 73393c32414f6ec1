// RANSAC over weighted 3D-3D correspondences: the inference-time outlier rejection of the
// paper's pipeline (docs/geometry.md, RANSAC).
//
// Each iteration fits WeightedSvdPose to a random sample of `sample_size` correspondences
// with positive weight and counts the correspondences that fit it. How a fit is measured is
// `inlier_metric`:
//   kReprojection (default): the stereo reprojection error in pixels of the target camera,
//       |pi(T p) - pi(q)| with pi(x, y, z) = (fu x / z, fv y / z, fu b / z), below
//       `inlier_threshold_px`. It is depth-aware: stereo depth error grows as z^2 / (fu b),
//       and a fixed 3D tolerance either rejects every far point or accepts every near one
//       wherever it points (below the motion between the frames, "no motion" passes).
//   kEuclidean: the 3D error |T p - q| below `inlier_threshold` metres (the public code, 4 m). With `adaptive`, the iteration count grows from `iterations` towards
// `max_iterations` until a clean sample has been drawn with probability `confidence` at the
// best inlier ratio seen (the public code draws a fixed 15). With `local_refinement`, every
// new best hypothesis is refit on its inliers and re-scored (LO-RANSAC). The result is
// always refit on all inliers of the best hypothesis, repeatedly until the set is stable:
// by weighted SVD, and then, with the reprojection metric and `refine_reprojection`, by
// Gauss-Newton on the reprojection error (stereo_refine.h), the maximum-likelihood pose
// under pixel noise. A pose the inliers do not pin down is not reported: with
// `max_translation_sigma` > 0, an inlier set whose translation standard deviation (from the
// refinement's covariance) exceeds it fails as kPoorlyConstrained (a handful of inliers, all
// far away or in one small patch).
// Seeded: the same inputs and options give the same result on every run and platform.
// Thread-safety: pure function; run one per thread for parallelism.
#ifndef NOCTUA_CORE_GEOMETRY_RANSAC_H_
#define NOCTUA_CORE_GEOMETRY_RANSAC_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"
#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

enum class InlierMetric { kReprojection, kEuclidean };
StatusOr<InlierMetric> ParseInlierMetric(std::string_view s);
std::string_view InlierMetricName(InlierMetric m);

struct RansacOptions {
  // Public defaults (docs/geometry.md, RANSAC): 15 iterations, 6 points, 4.0 m, early exit
  // at 0.6 (inlier_metric "euclidean").
  int iterations = 15;
  int sample_size = 6;
  std::string inlier_metric = "reprojection";  // InlierMetric
  double inlier_threshold_px = 2.0;  // reprojection: pixels in (u, v, d) of the target camera
  double inlier_threshold = 4.0;     // euclidean: metres, 3D error
  double early_exit_ratio = 0.6;  // stop once this fraction of weighted points are inliers
  int min_inliers = 6;            // fewer: the pair is not localized
  // Improvements over the public algorithm (set adaptive = false, local_refinement = false
  // and refit_rounds = 1 to get it exactly).
  bool adaptive = true;
  double confidence = 0.999;
  int max_iterations = 500;
  bool local_refinement = true;
  int refit_rounds = 5;  // refits of the final model on its inliers, until stable
  bool refine_reprojection = true;     // reprojection metric: Gauss-Newton final refit
  // Metres; 0: no check (reprojection + refinement only). 0.1: a pose whose translation is
  // uncertain by more than 10 cm (1 sigma), or whose inliers Gauss-Newton cannot refine, is
  // not reported (measured on SIFT and SURF: the errors stay within a few sigma).
  double max_translation_sigma = 0.1;
  int64_t seed = 0;

  // INVALID_ARGUMENT naming the field ("ransac.sample_size: ...") for nonsense values.
  Status Validate() const;
  void VisitFields(FieldVisitor& v);
  InlierMetric Metric() const;  // after Validate(); an invalid string gives the default
};

enum class RansacOutcome {
  kSuccess,
  kTooFewPoints,   // fewer weighted correspondences than a sample needs
  kDegenerate,     // every sample drawn was degenerate (collinear or coincident points)
  kTooFewInliers,  // the best hypothesis has fewer than min_inliers inliers
  kPoorlyConstrained,  // the inliers leave the translation uncertain (max_translation_sigma)
};
std::string_view RansacOutcomeName(RansacOutcome outcome);

struct RansacResult {
  RansacOutcome outcome = RansacOutcome::kTooFewPoints;
  SE3 T;                             // target ~= T * source; identity unless kSuccess
  std::vector<uint8_t> inlier_mask;  // one per correspondence; all 0 unless kSuccess
  int num_inliers = 0;               // of the best hypothesis, also when it was too few
  int num_candidates = 0;            // correspondences with positive weight
  int iterations = 0;                // hypotheses drawn
  // With the reprojection refinement: the inliers' RMS reprojection error (pixels) and the
  // translation's standard deviation along its worst direction (metres); 0 otherwise.
  double rms_px = 0;
  double translation_sigma = 0;
  double inlier_ratio() const {
    return num_candidates > 0 ? static_cast<double>(num_inliers) / num_candidates : 0.0;
  }
  bool ok() const { return outcome == RansacOutcome::kSuccess; }
};

// `camera`: the calibration at the image size the target points were back-projected with;
// required by the reprojection metric (INVALID_ARGUMENT without it), unused by euclidean.
// INVALID_ARGUMENT for malformed input (mismatched sizes, non-finite points or weights,
// negative weights, invalid options). A failure to localize is an OK status with a result
// whose outcome says why: never a garbage pose.
StatusOr<RansacResult> RunRansac(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                                 const Eigen::VectorXd& weights, const RansacOptions& options,
                                 const StereoCalibration* camera = nullptr);

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_RANSAC_H_
