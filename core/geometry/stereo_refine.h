// Maximum-likelihood refinement of a relative pose from stereo matches: Gauss-Newton on the
// reprojection error in the target camera's (u, v, d) coordinates,
//   min_T  sum_i w_i |pi(T p_i) - pi(q_i)|^2,   pi(x, y, z) = (fu x / z, fv y / z, fu b / z),
// which weighs each match by how well stereo measures it: a far point (small disparity,
// metres of depth error) pins the rotation through its bearing without dragging the
// translation, where the 3D least squares of WeightedSvdPose lets its depth error dominate.
// Used by RANSAC (ransac.h) on the final inlier set. Also returns the pose's covariance under
// the fit's own residual level, from which a caller can refuse an inlier set that does not
// constrain the pose (too few, or all in one small patch or at one depth).
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_GEOMETRY_STEREO_REFINE_H_
#define NOCTUA_CORE_GEOMETRY_STEREO_REFINE_H_

#include <vector>

#include <Eigen/Core>

#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"
#include "core/util/status.h"

namespace noctua {

struct StereoRefinement {
  SE3 T;                      // the refined target <- source transform
  double rms_px = 0;          // weighted RMS reprojection error at T (pixels)
  int iterations = 0;         // Gauss-Newton steps taken
  int used = 0;               // correspondences refined over: those the initial pose puts in
                              // front of the camera
  // Covariance of the left perturbation (translation rho, rotation phi) at T:
  // rms_px^2 * H^-1, with H the Gauss-Newton matrix of the weights normalised to mean 1.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  // Standard deviation of the translation along its worst direction (metres).
  double translation_sigma = 0;
};

// Refines `initial` over the correspondences `indices` (source p_i, target q_i, weights
// w_i > 0, the target points back-projected with `camera`). Stops after `max_iterations` or
// when a step moves the pose by less than 1e-10. Source points that `initial` puts behind
// the camera are left out. FAILED_PRECONDITION when fewer than 3 correspondences remain, a
// target point is not in front of the camera, or the normal equations are singular (a
// degenerate set).
StatusOr<StereoRefinement> RefinePoseStereo(const Eigen::Matrix3Xd& source,
                                            const Eigen::Matrix3Xd& target,
                                            const Eigen::VectorXd& weights,
                                            const std::vector<int>& indices,
                                            const StereoCalibration& camera, const SE3& initial,
                                            int max_iterations = 10);

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_STEREO_REFINE_H_
