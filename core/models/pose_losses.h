// Pose from weighted matches, ground-truth outlier rejection for training, and the keypoint
// and pose losses (docs/models.md, Stereo, pose and losses; paper eqs. keypoint_loss,
// pose_loss).
//
// Ground-truth inliers: the source points are moved into the target frame by the true T_ts,
// p_gt = T_ts p_s, and a match is an inlier when both its points are valid and
//   kStereo: the stereo projections (u, v, d) of p_gt and p_t are closer than the tolerance
//            in pixels (d = fu b / z). Depth-aware, like RANSAC's reprojection metric: a
//            metric tolerance larger than the motion between the frames passes matches
//            that point at "no motion", and one smaller rejects every far point;
//   kPlanar: the x-y (vehicle frame) part of R_sv^T (p_gt - p_t) is shorter than the tolerance
//            (public code: 3.0 m); the public code planarises T_ts first, here the full true
//            pose is used and only the error is projected onto the ground plane;
//   k3d:     |p_gt - p_t| < tolerance (public 4.0 m);
//   k2d:     the reprojections of p_gt and p_t into the target image are closer than the
//            tolerance in pixels (public 50 px).
// A pair with fewer than min_inliers inliers is not usable: no pose, no loss.
//
// Visible matches (the keypoint loss's default set, FindVisibleMatches): the source point is
// valid, p_gt is in front of the target camera and projects inside the target image, and the
// target's disparity at that pixel (nearest) is within a tolerance of fu b / z_gt: the true
// correspondence is in view and not hidden behind something nearer.
//
// Losses, per pair (LossReduction):
//   keypoint  k3d, kSum:  sum_i ||T_ts p_s^i - p_t^i||^2 over inliers (paper), metres
//             k3d, kMean: the same divided by 3 x (number of inliers) (public code's MSE)
//             kReprojection: the same with proj(T_ts p_s) - proj(p_t) in target pixels (u, v),
//             divided by 2 x (number of inliers) for kMean; proj(p_t) is the soft match itself.
//             With huber_px > 0, each match's squared distance e^2 becomes
//             2 huber_px e - huber_px^2 beyond huber_px (a bounded pull on far-off matches)
//   pose      kSum:  ||r - r_hat||^2 + lambda ||C C_hat^T - 1||_F^2 (paper)
//             kMean: mean over the 3 translation entries + lambda mean over the 9 rotation
//                    entries (public code; ||C C_hat^T - 1||_F = ||C_hat^T C - 1||_F)
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_MODELS_POSE_LOSSES_H_
#define NOCTUA_CORE_MODELS_POSE_LOSSES_H_

#include <ATen/core/Tensor.h>

#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"
#include "core/geometry/svd_pose_torch.h"
#include "core/models/model_options.h"
#include "core/util/status.h"

namespace noctua {

struct GroundTruthInlierOptions {
  OutlierCheck check = OutlierCheck::kStereo;
  double tolerance = 3.0;  // pixels (kStereo, k2d) or metres (kPlanar, k3d)
  int min_inliers = 6;
};

struct GroundTruthInliers {
  at::Tensor error;        // (B, N) the error the check thresholds
  at::Tensor inliers;      // (B, N) bool: valid and error < tolerance
  at::Tensor num_inliers;  // (B,) int64
  at::Tensor usable;       // (B,) bool: num_inliers >= min_inliers
};

// src_points, tgt_points (B, N, 3) matched points in their own camera frames; valid (B, N)
// bool (both points valid); T_ts (B, 4, 4) ground truth; T_sv the camera mounting;
// calibration of the target image (used by kStereo and k2d).
StatusOr<GroundTruthInliers> FindGroundTruthInliers(const at::Tensor& src_points,
                                                    const at::Tensor& tgt_points,
                                                    const at::Tensor& valid,
                                                    const at::Tensor& T_ts, const SE3& T_sv,
                                                    const StereoCalibration& calibration,
                                                    const GroundTruthInlierOptions& options);

// (B, N) bool, see above. target_disparity (B, H, W) or (B, 1, H, W): the target image's.
StatusOr<at::Tensor> FindVisibleMatches(const at::Tensor& src_points,
                                        const at::Tensor& source_valid, const at::Tensor& T_ts,
                                        const at::Tensor& target_disparity,
                                        const StereoCalibration& calibration, double tolerance_px);

// Weighted SVD pose (core/geometry/svd_pose_torch.h) of the usable pairs only, so that
// degenerate pairs (all weights zero) never enter the SVD and its backward; the others get
// the identity. weights (B, N) >= 0 (zero for outliers and invalid points); usable (B,) bool.
StatusOr<BatchedPose> EstimatePoseUsable(const at::Tensor& src_points,
                                         const at::Tensor& tgt_points, const at::Tensor& weights,
                                         const at::Tensor& usable);

// (B,) keypoint loss per pair over `inliers` (B, N); 0 for a pair without inliers.
// `calibration`: the target camera (kReprojection only).
StatusOr<at::Tensor> KeypointLossPerPair(const at::Tensor& src_points,
                                         const at::Tensor& tgt_points, const at::Tensor& T_ts,
                                         const at::Tensor& inliers, LossReduction reduction,
                                         KeypointLoss error = KeypointLoss::k3d,
                                         const StereoCalibration& calibration = {},
                                         double huber_px = 0);

// (B,) pose loss per pair of the estimate against T_ts (B, 4, 4); rotation_weight = lambda.
StatusOr<at::Tensor> PoseLossPerPair(const BatchedPose& estimate, const at::Tensor& T_ts,
                                     double rotation_weight, LossReduction reduction);

// Sum of per_pair (B,) over the usable (B,) bool pairs, divided by B: every pair of the batch
// counts, an unusable one as 0 (still part of the graph when none is usable). Dividing by B
// rather than by the usable count makes the loss of a batch the pair-weighted mean of its
// parts' losses, so a step's gradient does not depend on how data-parallel ranks and
// micro-batches split its batch (core/train/train_step.h).
at::Tensor MeanOverPairs(const at::Tensor& per_pair, const at::Tensor& usable);

// (B, 4, 4) homogeneous matrices of a BatchedPose.
at::Tensor PoseMatrices(const BatchedPose& pose);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_POSE_LOSSES_H_
