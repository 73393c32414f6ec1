#include "core/models/pair_pipeline.h"

#include <ATen/ATen.h>
#include <fmt/format.h>

#include "core/models/stereo_points.h"
#include "core/models/tensor_checks.h"

namespace noctua {

StatusOr<PairMatches> MatchPair(const FeatNetOutput& source, const FeatNetOutput& target,
                                const at::Tensor& source_disparity,
                                const at::Tensor& target_disparity, const StereoCamera& camera,
                                const MatcherOptions& matcher) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(source.keypoints, "source keypoints", {-1, -1, 2}));
  PairMatches out;
  out.source_keypoints = source.keypoints;
  NOCTUA_ASSIGN_OR_RETURN(out.matches,
                          MatchDense(source.keypoint_descriptors, source.keypoint_scores,
                                     target.descriptors, target.scores, matcher));
  NOCTUA_ASSIGN_OR_RETURN(out.source,
                          BackProjectKeypoints(source.keypoints, source_disparity, camera));
  NOCTUA_ASSIGN_OR_RETURN(
      out.target, BackProjectKeypoints(out.matches.target_points, target_disparity, camera));
  return CatchTorchErrors("match pair", [&]() -> StatusOr<PairMatches> {
    out.valid = out.source.valid & out.target.valid;
    out.target_disparity = target_disparity.dim() == 3 ? target_disparity.unsqueeze(1)
                                                       : target_disparity;
    out.source_descriptors = source.keypoint_descriptors;
    out.target_dense = target.descriptors;
    out.temperature = matcher.temperature;
    out.weights = at::where(out.valid, out.matches.weights, at::zeros_like(out.matches.weights));
    return out;
  });
}

StatusOr<FeatureLosses> ComputeFeatureLosses(const PairMatches& m, const at::Tensor& T_ts,
                                             const SE3& T_sv, const StereoCalibration& calibration,
                                             const FeatureLossOptions& options) {
  FeatureLosses out;
  NOCTUA_ASSIGN_OR_RETURN(out.inliers,
                          FindGroundTruthInliers(m.source.points, m.target.points, m.valid, T_ts,
                                                 T_sv, calibration, options.inliers));
  const bool visible = options.supervision == KeypointSupervision::kVisible;
  if (visible) {
    NOCTUA_ASSIGN_OR_RETURN(
        at::Tensor v, FindVisibleMatches(m.source.points, m.source.valid, T_ts,
                                         m.target_disparity, calibration,
                                         options.visibility_tolerance));
    // The target end must have depth too: its 3D point enters the loss.
    out.supervised = v & m.valid.to(at::kBool);
  } else {
    out.supervised = out.inliers.inliers;
  }
  return CatchTorchErrors("feature losses", [&]() -> StatusOr<FeatureLosses> {
    const at::Tensor kp_usable = visible
        ? out.supervised.sum(1) >= options.inliers.min_inliers
        : out.inliers.usable;
    out.num_usable = (kp_usable | out.inliers.usable).sum().item<int64_t>();
    const double huber =
        visible && options.keypoint == KeypointLoss::kReprojection ? options.inliers.tolerance : 0;
    NOCTUA_ASSIGN_OR_RETURN(at::Tensor kp,
                            KeypointLossPerPair(m.source.points, m.target.points, T_ts,
                                                out.supervised, options.reduction,
                                                options.keypoint, calibration, huber));
    out.keypoint = MeanOverPairs(kp, kp_usable);
    // Matching loss: -log p(true correspondence), averaged over each pair's supervised matches.
    at::Tensor truth = ProjectPoints(TransformPoints(T_ts.to(m.source.points.scalar_type()),
                                                     m.source.points.detach()),
                                     calibration);
    truth = at::where(out.supervised.unsqueeze(-1), truth, at::zeros_like(truth));
    NOCTUA_ASSIGN_OR_RETURN(at::Tensor logp,
                            MatchLogProbability(m.source_descriptors, m.target_dense,
                                                m.matches.log_normaliser, truth, m.temperature));
    at::Tensor sup = out.supervised.to(logp.scalar_type());
    at::Tensor nll = -(at::where(out.supervised, logp, at::zeros_like(logp))).sum(1) /
                     sup.sum(1).clamp_min(1.0);
    out.match = MeanOverPairs(nll, kp_usable);
    at::Tensor w = at::where(out.inliers.inliers, m.weights, at::zeros_like(m.weights));
    if (options.pose) {
      NOCTUA_ASSIGN_OR_RETURN(out.estimate, EstimatePoseUsable(m.source.points, m.target.points,
                                                               w, out.inliers.usable));
      NOCTUA_ASSIGN_OR_RETURN(at::Tensor pl, PoseLossPerPair(out.estimate, T_ts,
                                                             options.rotation_weight,
                                                             options.reduction));
      out.pose = MeanOverPairs(pl, out.inliers.usable);
    } else {
      const int64_t B = m.source.points.size(0);
      const at::TensorOptions opt = m.source.points.options().requires_grad(false);
      out.estimate = {at::eye(3, opt).unsqueeze(0).repeat({B, 1, 1}), at::zeros({B, 3}, opt)};
      out.pose = at::zeros({}, opt);
    }
    return out;
  });
}

StatusOr<std::vector<RansacResult>> RansacPoses(const PairMatches& m,
                                                const StereoCalibration& calibration,
                                                const RansacOptions& options) {
  NOCTUA_RETURN_IF_ERROR(CheckShape(m.source.points, "source points", {-1, -1, 3}));
  at::Tensor ps, pt, w;
  Status s = CatchTorchErrors("ransac inputs", [&]() -> Status {
    ps = m.source.points.detach().to(at::kCPU, at::kDouble).contiguous();
    pt = m.target.points.detach().to(at::kCPU, at::kDouble).contiguous();
    w = m.weights.detach().to(at::kCPU, at::kDouble).contiguous();
    return Status::Ok();
  });
  NOCTUA_RETURN_IF_ERROR(s);
  const int64_t B = ps.size(0), N = ps.size(1);
  auto a = ps.accessor<double, 3>();
  auto b = pt.accessor<double, 3>();
  auto c = w.accessor<double, 2>();
  std::vector<RansacResult> results;
  for (int64_t i = 0; i < B; ++i) {
    Eigen::Matrix3Xd P(3, N), Q(3, N);
    Eigen::VectorXd W(N);
    for (int64_t j = 0; j < N; ++j) {
      for (int k = 0; k < 3; ++k) {
        P(k, j) = a[i][j][k];
        Q(k, j) = b[i][j][k];
      }
      W(j) = c[i][j];
    }
    NOCTUA_ASSIGN_OR_RETURN(RansacResult r, RunRansac(P, Q, W, options, &calibration));
    results.push_back(std::move(r));
  }
  return results;
}

}  // namespace noctua
