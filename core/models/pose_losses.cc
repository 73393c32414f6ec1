#include "core/models/pose_losses.h"

#include <algorithm>

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <fmt/format.h>

#include "core/models/feature_ops.h"
#include "core/models/stereo_points.h"
#include "core/models/tensor_checks.h"

namespace noctua {

StatusOr<GroundTruthInliers> FindGroundTruthInliers(const at::Tensor& src_points,
                                                    const at::Tensor& tgt_points,
                                                    const at::Tensor& valid,
                                                    const at::Tensor& T_ts, const SE3& T_sv,
                                                    const StereoCalibration& calibration,
                                                    const GroundTruthInlierOptions& options) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(src_points, "source points", {-1, -1, 3}));
  const int64_t B = src_points.size(0), N = src_points.size(1);
  NOCTUA_RETURN_IF_ERROR(CheckShape(tgt_points, "target points", {B, N, 3}));
  NOCTUA_RETURN_IF_ERROR(CheckShape(valid, "valid", {B, N}));
  NOCTUA_RETURN_IF_ERROR(CheckShape(T_ts, "T_ts", {B, 4, 4}));
  if (!(options.tolerance > 0)) return InvalidArgumentError("outlier tolerance must be > 0");
  return CatchTorchErrors("ground-truth inliers", [&]() -> StatusOr<GroundTruthInliers> {
    c10::NoGradGuard no_grad;
    at::Tensor ps = src_points.detach(), pt = tgt_points.detach();
    at::Tensor p_gt = TransformPoints(T_ts.to(ps.scalar_type()), ps);  // (B, N, 3)
    GroundTruthInliers out;
    switch (options.check) {
      case OutlierCheck::kStereo: {
        auto stereo = [&](const at::Tensor& p) {
          at::Tensor z = p.select(-1, 2);
          return at::stack({ProjectPoints(p, calibration).select(-1, 0),
                            ProjectPoints(p, calibration).select(-1, 1),
                            calibration.fu * calibration.baseline / z},
                           -1);
        };
        // Behind the camera: no projection; inf fails the test below.
        at::Tensor behind = (p_gt.select(-1, 2) <= 0) | (pt.select(-1, 2) <= 0);
        out.error = at::where(behind, at::full_like(behind, INFINITY, ps.options()),
                              (stereo(p_gt) - stereo(pt)).norm(2, -1));
        break;
      }
      case OutlierCheck::kPlanar: {
        at::Tensor R_sv = Se3ToTensor(T_sv, ps.options()).narrow(0, 0, 3).narrow(1, 0, 3);
        at::Tensor e_v = at::matmul(p_gt - pt, R_sv);  // rows: (R_sv^T e)^T
        out.error = e_v.narrow(-1, 0, 2).norm(2, -1);
        break;
      }
      case OutlierCheck::k3d:
        out.error = (p_gt - pt).norm(2, -1);
        break;
      case OutlierCheck::k2d:
        out.error = (ProjectPoints(p_gt, calibration) - ProjectPoints(pt, calibration)).norm(2, -1);
        break;
    }
    // A ground-truth point behind the camera has no meaningful 2D error: NaN compares false.
    out.inliers = valid.to(at::kBool) & (out.error < options.tolerance);
    out.num_inliers = out.inliers.sum(1);
    out.usable = out.num_inliers >= options.min_inliers;
    return out;
  });
}

StatusOr<at::Tensor> FindVisibleMatches(const at::Tensor& src_points,
                                        const at::Tensor& source_valid, const at::Tensor& T_ts,
                                        const at::Tensor& target_disparity,
                                        const StereoCalibration& c, double tolerance_px) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(src_points, "source points", {-1, -1, 3}));
  const int64_t B = src_points.size(0), N = src_points.size(1);
  NOCTUA_RETURN_IF_ERROR(CheckShape(source_valid, "source valid", {B, N}));
  NOCTUA_RETURN_IF_ERROR(CheckShape(T_ts, "T_ts", {B, 4, 4}));
  at::Tensor disp = target_disparity;
  if (disp.defined() && disp.dim() == 3) disp = disp.unsqueeze(1);
  NOCTUA_RETURN_IF_ERROR(CheckShape(disp, "target disparity", {B, 1, -1, -1}));
  if (!(tolerance_px > 0)) return InvalidArgumentError("visibility tolerance must be > 0");
  return CatchTorchErrors("visible matches", [&]() -> StatusOr<at::Tensor> {
    c10::NoGradGuard no_grad;
    const int64_t H = disp.size(2), W = disp.size(3);
    at::Tensor p_gt = TransformPoints(T_ts.to(src_points.scalar_type()), src_points.detach());
    at::Tensor z = p_gt.select(-1, 2);
    at::Tensor front = z > 0;
    at::Tensor uv = ProjectPoints(p_gt, c);
    at::Tensor u = uv.select(-1, 0), v = uv.select(-1, 1);
    at::Tensor inside = front & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1);
    // Sample at a safe place where outside; the mask drops those.
    at::Tensor safe = at::where(inside.unsqueeze(-1), uv, at::zeros_like(uv));
    at::Tensor seen = SampleNearest(disp.to(src_points.device(), src_points.scalar_type()), safe)
                          .squeeze(-1);
    at::Tensor expected = c.fu * c.baseline / at::where(front, z, at::ones_like(z));
    return source_valid.to(at::kBool) & inside & at::isfinite(seen) &
           ((seen - expected).abs() < tolerance_px);
  });
}

StatusOr<BatchedPose> EstimatePoseUsable(const at::Tensor& src_points,
                                         const at::Tensor& tgt_points, const at::Tensor& weights,
                                         const at::Tensor& usable) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(src_points, "source points", {-1, -1, 3}));
  const int64_t B = src_points.size(0);
  NOCTUA_RETURN_IF_ERROR(CheckShape(usable, "usable", {B}));
  return CatchTorchErrors("pose", [&]() -> StatusOr<BatchedPose> {
    const at::TensorOptions opt = src_points.options().requires_grad(false);
    BatchedPose out{at::eye(3, opt).unsqueeze(0).repeat({B, 1, 1}), at::zeros({B, 3}, opt)};
    at::Tensor idx = at::nonzero(usable.to(at::kBool)).squeeze(1);
    if (idx.numel() == 0) return out;
    NOCTUA_ASSIGN_OR_RETURN(BatchedPose sub,
                            WeightedSvdPoseBatched(src_points.index_select(0, idx),
                                                   tgt_points.index_select(0, idx),
                                                   weights.index_select(0, idx)));
    // index_copy keeps the gradient of the estimated elements.
    out.rotation = out.rotation.index_copy(0, idx, sub.rotation);
    out.translation = out.translation.index_copy(0, idx, sub.translation);
    return out;
  });
}

StatusOr<at::Tensor> KeypointLossPerPair(const at::Tensor& src_points,
                                         const at::Tensor& tgt_points, const at::Tensor& T_ts,
                                         const at::Tensor& inliers, LossReduction reduction,
                                         KeypointLoss error,
                                         const StereoCalibration& calibration,
                                         double huber_px) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(src_points, "source points", {-1, -1, 3}));
  const int64_t B = src_points.size(0), N = src_points.size(1);
  NOCTUA_RETURN_IF_ERROR(CheckShape(tgt_points, "target points", {B, N, 3}));
  NOCTUA_RETURN_IF_ERROR(CheckShape(T_ts, "T_ts", {B, 4, 4}));
  NOCTUA_RETURN_IF_ERROR(CheckShape(inliers, "inliers", {B, N}));
  return CatchTorchErrors("keypoint loss", [&]() -> StatusOr<at::Tensor> {
    at::Tensor p_gt = TransformPoints(T_ts.to(src_points.scalar_type()), src_points);
    at::Tensor mask = inliers.to(src_points.scalar_type());
    const bool pixels = error == KeypointLoss::kReprojection;
    at::Tensor diff = pixels ? ProjectPoints(p_gt, calibration) - ProjectPoints(tgt_points, calibration)
                             : p_gt - tgt_points;
    at::Tensor sq = diff.pow(2).sum(-1);  // (B, N)
    if (huber_px > 0) {
      // sqrt only where it is needed and differentiable (e > huber_px > 0).
      at::Tensor far = sq > huber_px * huber_px;
      at::Tensor e = at::where(far, sq, at::ones_like(sq)).sqrt();
      sq = at::where(far, 2.0 * huber_px * e - huber_px * huber_px, sq);
    }
    // where() keeps NaN of invalid points (and of points behind the camera) out of the sum
    // and its gradient.
    at::Tensor total = at::where(inliers.to(at::kBool), sq, at::zeros_like(sq)).sum(1);
    if (reduction == LossReduction::kSum) return total;
    return total / ((pixels ? 2.0 : 3.0) * mask.sum(1)).clamp_min(1.0);
  });
}

StatusOr<at::Tensor> PoseLossPerPair(const BatchedPose& estimate, const at::Tensor& T_ts,
                                     double rotation_weight, LossReduction reduction) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(estimate.rotation, "estimated rotation", {-1, 3, 3}));
  const int64_t B = estimate.rotation.size(0);
  NOCTUA_RETURN_IF_ERROR(CheckShape(estimate.translation, "estimated translation", {B, 3}));
  NOCTUA_RETURN_IF_ERROR(CheckShape(T_ts, "T_ts", {B, 4, 4}));
  return CatchTorchErrors("pose loss", [&]() -> StatusOr<at::Tensor> {
    at::Tensor T = T_ts.to(estimate.rotation.scalar_type());
    at::Tensor C = T.narrow(1, 0, 3).narrow(2, 0, 3);
    at::Tensor r = T.narrow(1, 0, 3).select(2, 3);
    at::Tensor eye = at::eye(3, C.options()).unsqueeze(0);
    at::Tensor rot = (at::matmul(C, estimate.rotation.transpose(1, 2)) - eye).pow(2).sum({1, 2});
    at::Tensor trans = (r - estimate.translation).pow(2).sum(1);
    if (reduction == LossReduction::kMean) {
      rot = rot / 9.0;
      trans = trans / 3.0;
    }
    return trans + rotation_weight * rot;
  });
}

at::Tensor MeanOverPairs(const at::Tensor& per_pair, const at::Tensor& usable) {
  at::Tensor masked = at::where(usable.to(at::kBool), per_pair, at::zeros_like(per_pair));
  return masked.sum() / static_cast<double>(std::max<int64_t>(per_pair.numel(), 1));
}

at::Tensor PoseMatrices(const BatchedPose& pose) {
  const int64_t B = pose.rotation.size(0);
  at::Tensor top = at::cat({pose.rotation, pose.translation.unsqueeze(2)}, 2);  // (B, 3, 4)
  at::Tensor bottom = at::zeros({B, 1, 4}, pose.rotation.options());
  bottom.select(2, 3).fill_(1.0);
  return at::cat({top, bottom}, 1);
}

}  // namespace noctua
