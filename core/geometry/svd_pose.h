// Weighted rigid alignment (Kabsch with the determinant fix), double precision, for inference
// and RANSAC. The batched, differentiable torch version is svd_pose_torch.h; both solve
//   min_{C, r}  sum_i w_i | C p_i + r - q_i |^2
// with weighted centroids p_bar, q_bar, H = sum_i w_i (q_i - q_bar)(p_i - p_bar)^T / sum w,
// H = U S V^T, C = U diag(1, 1, det(U) det(V)) V^T, r = q_bar - C p_bar.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_GEOMETRY_SVD_POSE_H_
#define NOCTUA_CORE_GEOMETRY_SVD_POSE_H_

#include <vector>

#include <Eigen/Core>

#include "core/geometry/se3.h"
#include "core/util/status.h"

namespace noctua {

// The transform T with target ~= T * source. `source` and `target` are 3 x N, `weights` has N
// non-negative entries. INVALID_ARGUMENT for mismatched sizes, non-finite values or negative
// weights; FAILED_PRECONDITION when fewer than 3 points carry weight, or the weighted points
// are collinear (rotation about their line undetermined).
StatusOr<SE3> WeightedSvdPose(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                              const Eigen::VectorXd& weights);

// Same, over the columns named by `indices` only (RANSAC samples and inlier refits). The
// inputs are trusted (RANSAC has validated them): only the rank conditions are checked.
StatusOr<SE3> WeightedSvdPoseSubset(const Eigen::Matrix3Xd& source,
                                    const Eigen::Matrix3Xd& target,
                                    const Eigen::VectorXd& weights,
                                    const std::vector<int>& indices);

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_SVD_POSE_H_
