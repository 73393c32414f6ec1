#include "core/geometry/svd_pose_torch.h"

#include <ATen/ATen.h>
#include <fmt/format.h>

namespace noctua {
namespace {

std::string Shape(const at::Tensor& t) {
  std::string s = "[";
  for (int64_t i = 0; i < t.dim(); ++i) s += (i ? ", " : "") + std::to_string(t.size(i));
  return s + "]";
}

}  // namespace

StatusOr<BatchedPose> WeightedSvdPoseBatched(const at::Tensor& source, const at::Tensor& target,
                                             const at::Tensor& weights) {
  if (!source.defined() || !target.defined() || !weights.defined()) {
    return InvalidArgumentError("svd pose: undefined tensor");
  }
  if (source.dim() != 3 || source.size(2) != 3 || !source.sizes().equals(target.sizes())) {
    return InvalidArgumentError(fmt::format(
        "svd pose: source {} and target {} must both be (B, N, 3)", Shape(source), Shape(target)));
  }
  if (weights.dim() != 2 || weights.size(0) != source.size(0) ||
      weights.size(1) != source.size(1)) {
    return InvalidArgumentError(fmt::format("svd pose: weights {} must be (B, N) = ({}, {})",
                                            Shape(weights), source.size(0), source.size(1)));
  }
  if (!at::isFloatingType(source.scalar_type()) || source.scalar_type() != target.scalar_type() ||
      source.scalar_type() != weights.scalar_type()) {
    return InvalidArgumentError("svd pose: source, target and weights must share a float dtype");
  }
  if (source.device() != target.device() || source.device() != weights.device()) {
    return InvalidArgumentError("svd pose: source, target and weights must share a device");
  }

  const double eps = source.scalar_type() == at::kDouble ? 1e-12 : 1e-8;
  at::Tensor w = weights.unsqueeze(-1);                          // (B, N, 1)
  at::Tensor wsum = w.sum(1, /*keepdim=*/true).clamp_min(eps);  // (B, 1, 1)
  at::Tensor p_bar = (w * source).sum(1, true) / wsum;           // (B, 1, 3)
  at::Tensor q_bar = (w * target).sum(1, true) / wsum;
  at::Tensor pc = source - p_bar;
  at::Tensor qc = target - q_bar;
  at::Tensor H = at::matmul((qc * w).transpose(1, 2), pc) / wsum;  // (B, 3, 3) = sum w q p^T

  auto [U, S, Vh] = at::linalg_svd(H, /*full_matrices=*/false);
  // det(U) det(V) = +-1 per element; no gradient flows through the sign.
  at::Tensor sign = at::sign(at::linalg_det(U) * at::linalg_det(Vh)).detach();
  at::Tensor ones = at::ones_like(sign);
  at::Tensor d = at::stack({ones, ones, sign}, -1);  // (B, 3)
  at::Tensor R = at::matmul(U * d.unsqueeze(1), Vh);   // U diag(d) V^T
  at::Tensor t = q_bar.squeeze(1) - at::matmul(R, p_bar.transpose(1, 2)).squeeze(-1);
  return BatchedPose{R, t};
}

}  // namespace noctua
