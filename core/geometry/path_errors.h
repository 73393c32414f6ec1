// Path-following errors of the paper (docs/conventions.md, Frames and poses): for an estimated
// and a true relative pose, both in the vehicle frame, xi = log(T_est_v^-1 T_gt_v); the
// longitudinal error dx and lateral error dy are xi's x and y translation components (metres)
// and the yaw error dtheta its z rotation component (degrees). Aggregates give root mean
// square, mean absolute and median absolute values over the localized pairs of a set, inlier
// counts and the success rate.
// Thread-safety: PathErrorAccumulator is not thread-safe (one per thread, then Merge).
#ifndef NOCTUA_CORE_GEOMETRY_PATH_ERRORS_H_
#define NOCTUA_CORE_GEOMETRY_PATH_ERRORS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry/frames.h"

namespace noctua {

struct PathError {
  double dx = 0;          // longitudinal, metres (signed)
  double dy = 0;          // lateral, metres (signed)
  double dtheta_deg = 0;  // yaw, degrees (signed)
};

PathError ComputePathError(const VehicleRelativePose& estimate, const VehicleRelativePose& truth);

// A pair is a success when its planar error sqrt(dx^2 + dy^2) <= max_translation (m) and
// |dtheta| <= max_yaw_deg.
struct SuccessCriterion {
  double max_translation = 0.25;
  double max_yaw_deg = 2.0;
  bool IsSuccess(const PathError& e) const;
};

struct PathErrorSummary {
  int64_t pairs = 0;      // localized + failed
  int64_t localized = 0;  // pairs with a pose (errors are over these)
  int64_t failed = 0;     // pairs the method reported no pose for
  double rms_dx = 0, rms_dy = 0, rms_dtheta_deg = 0;
  double mean_abs_dx = 0, mean_abs_dy = 0, mean_abs_dtheta_deg = 0;
  double median_abs_dx = 0, median_abs_dy = 0, median_abs_dtheta_deg = 0;
  // No error figure exists when no pair was localized (the fields above are then 0):
  // tables print "-" for them.
  bool has_errors() const { return localized > 0; }
  double mean_inliers = 0;  // over all pairs; a failed pair counts its inliers too (often 0)
  double success_rate = 0;  // successes / pairs; a failure is not a success
};

class PathErrorAccumulator {
 public:
  explicit PathErrorAccumulator(SuccessCriterion criterion = {}) : criterion_(criterion) {}

  void AddLocalized(const PathError& error, int64_t inliers);
  void AddFailure(int64_t inliers);
  void Merge(const PathErrorAccumulator& other);

  PathErrorSummary Summary() const;

 private:
  SuccessCriterion criterion_;
  int64_t localized_ = 0, failed_ = 0, successes_ = 0;
  double sq_dx_ = 0, sq_dy_ = 0, sq_dth_ = 0;
  double abs_dx_ = 0, abs_dy_ = 0, abs_dth_ = 0;
  double inliers_ = 0;
  std::vector<double> abs_dx_list_, abs_dy_list_, abs_dth_list_;  // for the medians
};

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_PATH_ERRORS_H_
