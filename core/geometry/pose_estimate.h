// PoseEstimate: what every localization path reports for one image pair: RANSAC's verdict,
// the relative pose, its inlier counts and the matched pixels. The learned inference
// (core/inference/pair_inference.h), the classical one (core/features/classical_localizer.h)
// and the Localizer interface (core/localize/localizer.h) all return it, the last two with
// their own extras on top. RansacResult (ransac.h) stays RANSAC's own, lower-level answer
// over 3D correspondences.
// Thread-safety: a plain value.
#ifndef NOCTUA_CORE_GEOMETRY_POSE_ESTIMATE_H_
#define NOCTUA_CORE_GEOMETRY_POSE_ESTIMATE_H_

#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "core/geometry/frames.h"
#include "core/geometry/ransac.h"

namespace noctua {

struct PoseEstimate {
  RansacOutcome outcome = RansacOutcome::kTooFewPoints;
  RelativePose T_target_source;  // identity unless localized
  int inliers = 0;     // of RANSAC's best hypothesis, also when too few to localize
  int candidates = 0;  // matches that entered RANSAC (positive weight)
  // The translation's standard deviation along its worst direction (metres), from the
  // reprojection refinement's covariance (RansacResult); 0 when not computed.
  double translation_sigma = 0;
  // For pictures and diagnostics: the matched pixels (source, target), one per match, and
  // which of them RANSAC kept.
  std::vector<Eigen::Vector2d> source_points, target_points;
  std::vector<uint8_t> inlier_mask;

  bool localized() const { return outcome == RansacOutcome::kSuccess; }
  double inlier_ratio() const {
    return candidates > 0 ? static_cast<double>(inliers) / candidates : 0.0;
  }
  // Takes RANSAC's verdict, pose (when it succeeded), counts, sigma and mask; the matched
  // pixels are the caller's.
  void SetFromRansac(RansacResult r) {
    outcome = r.outcome;
    if (r.ok()) T_target_source = RelativePose(r.T);
    inliers = r.num_inliers;
    candidates = r.num_candidates;
    translation_sigma = r.translation_sigma;
    inlier_mask = std::move(r.inlier_mask);
  }
};

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_POSE_ESTIMATE_H_
