#include "core/geometry/svd_pose.h"

#include <cmath>

#include <Eigen/SVD>
#include <fmt/format.h>

namespace noctua {
namespace {

// Relative size of the second singular value below which the points count as collinear.
constexpr double kCollinearRatio = 1e-10;

template <typename IndexRange>
StatusOr<SE3> Solve(const Eigen::Matrix3Xd& P, const Eigen::Matrix3Xd& Q,
                    const Eigen::VectorXd& w, const IndexRange& idx) {
  double wsum = 0;
  int weighted = 0;
  Eigen::Vector3d p_bar = Eigen::Vector3d::Zero(), q_bar = Eigen::Vector3d::Zero();
  for (int i : idx) {
    if (w(i) <= 0) continue;
    wsum += w(i);
    ++weighted;
    p_bar += w(i) * P.col(i);
    q_bar += w(i) * Q.col(i);
  }
  if (weighted < 3 || !(wsum > 0)) {
    return FailedPreconditionError(
        fmt::format("svd pose: {} points carry weight, need at least 3", weighted));
  }
  p_bar /= wsum;
  q_bar /= wsum;
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (int i : idx) {
    if (w(i) <= 0) continue;
    H += w(i) * (Q.col(i) - q_bar) * (P.col(i) - p_bar).transpose();
  }
  H /= wsum;
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d s = svd.singularValues();
  if (!(s(0) > 0) || s(1) <= kCollinearRatio * s(0)) {
    return FailedPreconditionError("svd pose: the weighted points are collinear or coincident");
  }
  const Eigen::Matrix3d& U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Vector3d d(1.0, 1.0, (U.determinant() * V.determinant()) < 0 ? -1.0 : 1.0);
  const Eigen::Matrix3d C = U * d.asDiagonal() * V.transpose();
  return SE3(C, q_bar - C * p_bar);
}

// 0, 1, ..., n-1 without materialising it.
struct Iota {
  int n;
  struct It {
    int i;
    int operator*() const { return i; }
    It& operator++() {
      ++i;
      return *this;
    }
    bool operator!=(const It& o) const { return i != o.i; }
  };
  It begin() const { return {0}; }
  It end() const { return {n}; }
};

}  // namespace

StatusOr<SE3> WeightedSvdPose(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                              const Eigen::VectorXd& weights) {
  const Eigen::Index n = source.cols();
  if (target.cols() != n || weights.size() != n) {
    return InvalidArgumentError(fmt::format(
        "svd pose: {} source points, {} target points and {} weights", n, target.cols(),
        weights.size()));
  }
  if (!source.allFinite() || !target.allFinite()) {
    return InvalidArgumentError("svd pose: points must be finite");
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!std::isfinite(weights(i)) || weights(i) < 0) {
      return InvalidArgumentError(
          fmt::format("svd pose: weights[{}] = {} must be finite and >= 0", i, weights(i)));
    }
  }
  return Solve(source, target, weights, Iota{static_cast<int>(n)});
}

StatusOr<SE3> WeightedSvdPoseSubset(const Eigen::Matrix3Xd& source,
                                    const Eigen::Matrix3Xd& target,
                                    const Eigen::VectorXd& weights,
                                    const std::vector<int>& indices) {
  return Solve(source, target, weights, indices);
}

}  // namespace noctua
