// RANSAC over weighted 3D-3D correspondences: the inference-time outlier rejection of the
// paper's pipeline (method.md section 5).
//
// Each iteration fits WeightedSvdPose to a random sample of `sample_size` correspondences
// with positive weight and counts the correspondences whose 3D error |T p - q| is below
// `inlier_threshold`. With `adaptive`, the iteration count grows from `iterations` towards
// `max_iterations` until a clean sample has been drawn with probability `confidence` at the
// best inlier ratio seen (the public code draws a fixed 15). With `local_refinement`, every
// new best hypothesis is refit on its inliers and re-scored (LO-RANSAC). The result is
// always refit on all inliers of the best hypothesis, repeatedly until the set is stable.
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
#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

struct RansacOptions {
  // Public defaults (method.md section 5): 15 iterations, 6 points, 4.0 m, early exit at 0.6.
  int iterations = 15;
  int sample_size = 6;
  double inlier_threshold = 4.0;  // metres, 3D Euclidean error
  double early_exit_ratio = 0.6;  // stop once this fraction of weighted points are inliers
  int min_inliers = 6;            // fewer: the pair is not localized
  // Improvements over the public algorithm (set adaptive = false, local_refinement = false
  // and refit_rounds = 1 to get it exactly).
  bool adaptive = true;
  double confidence = 0.999;
  int max_iterations = 500;
  bool local_refinement = true;
  int refit_rounds = 5;  // refits of the final model on its inliers, until stable
  int64_t seed = 0;

  // INVALID_ARGUMENT naming the field ("ransac.sample_size: ...") for nonsense values.
  Status Validate() const;
  void VisitFields(FieldVisitor& v);
};

enum class RansacOutcome {
  kSuccess,
  kTooFewPoints,   // fewer weighted correspondences than a sample needs
  kDegenerate,     // every sample drawn was degenerate (collinear or coincident points)
  kTooFewInliers,  // the best hypothesis has fewer than min_inliers inliers
};
std::string_view RansacOutcomeName(RansacOutcome outcome);

struct RansacResult {
  RansacOutcome outcome = RansacOutcome::kTooFewPoints;
  SE3 T;                             // target ~= T * source; identity unless kSuccess
  std::vector<uint8_t> inlier_mask;  // one per correspondence; all 0 unless kSuccess
  int num_inliers = 0;               // of the best hypothesis, also when it was too few
  int num_candidates = 0;            // correspondences with positive weight
  int iterations = 0;                // hypotheses drawn
  double inlier_ratio() const {
    return num_candidates > 0 ? static_cast<double>(num_inliers) / num_candidates : 0.0;
  }
  bool ok() const { return outcome == RansacOutcome::kSuccess; }
};

// INVALID_ARGUMENT for malformed input (mismatched sizes, non-finite points or weights,
// negative weights, invalid options). A failure to localize is an OK status with a result
// whose outcome says why: never a garbage pose.
StatusOr<RansacResult> RunRansac(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                                 const Eigen::VectorXd& weights, const RansacOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_RANSAC_H_
