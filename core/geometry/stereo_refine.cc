#include "core/geometry/stereo_refine.h"

#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <fmt/format.h>

namespace noctua {
namespace {

using Matrix36 = Eigen::Matrix<double, 3, 6>;
using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Vector6 = Eigen::Matrix<double, 6, 1>;

// pi(x) without the principal point, which cancels in every difference.
Eigen::Vector3d Pi(const Eigen::Vector3d& x, double fu, double fv, double fub) {
  return Eigen::Vector3d(fu * x.x() / x.z(), fv * x.y() / x.z(), fub / x.z());
}

// Normal equations of the residuals at T; false if a transformed point is not in front of
// the camera. w_scale multiplies every weight (the covariance uses weights of mean 1).
struct Normal {
  Matrix6 H = Matrix6::Zero();
  Vector6 g = Vector6::Zero();
  double cost = 0;  // sum w |r|^2
};
bool Accumulate(const SE3& T, const Eigen::Matrix3Xd& P, const Eigen::Matrix3Xd& Q,
                const Eigen::VectorXd& w, const std::vector<int>& idx, const StereoCalibration& c,
                double w_scale, Normal* n) {
  const double fu = c.fu, fv = c.fv, fub = c.fu * c.baseline;
  *n = Normal{};
  for (int i : idx) {
    const Eigen::Vector3d x = T * Eigen::Vector3d(P.col(i));
    if (!(x.z() > 0)) return false;
    const Eigen::Vector3d r = Pi(x, fu, fv, fub) - Pi(Q.col(i), fu, fv, fub);
    const double iz = 1.0 / x.z(), iz2 = iz * iz;
    Eigen::Matrix3d Jpi;
    Jpi << fu * iz, 0, -fu * x.x() * iz2,  //
        0, fv * iz, -fv * x.y() * iz2,     //
        0, 0, -fub * iz2;
    Matrix36 Jx;  // d(exp(delta) x) / d delta at 0, delta = (rho, phi)
    Jx.leftCols<3>().setIdentity();
    Jx.rightCols<3>() = -Hat(x);
    const Matrix36 J = Jpi * Jx;
    const double wi = w(i) * w_scale;
    n->H.noalias() += wi * J.transpose() * J;
    n->g.noalias() += wi * J.transpose() * r;
    n->cost += wi * r.squaredNorm();
  }
  return true;
}

}  // namespace

StatusOr<StereoRefinement> RefinePoseStereo(const Eigen::Matrix3Xd& P, const Eigen::Matrix3Xd& Q,
                                            const Eigen::VectorXd& w,
                                            const std::vector<int>& idx,
                                            const StereoCalibration& camera, const SE3& initial,
                                            int max_iterations) {
  if (idx.size() < 3) {
    return FailedPreconditionError(
        fmt::format("stereo refinement: {} correspondences (needs 3)", idx.size()));
  }
  // A source point that the initial pose puts behind the camera has no reprojection error:
  // it is left out (an outlier of that pose), instead of failing the whole refinement.
  std::vector<int> used;
  used.reserve(idx.size());
  double w_sum = 0;
  for (int i : idx) {
    if (!(Q(2, i) > 0)) {
      return FailedPreconditionError("stereo refinement: a target point is not in front");
    }
    if (!((initial * Eigen::Vector3d(P.col(i))).z() > 0)) continue;
    used.push_back(i);
    w_sum += w(i);
  }
  if (used.size() < 3) {
    return FailedPreconditionError(fmt::format(
        "stereo refinement: {} of {} source points in front of the camera at the initial pose "
        "(needs 3)", used.size(), idx.size()));
  }
  if (!(w_sum > 0)) return FailedPreconditionError("stereo refinement: no weight");

  StereoRefinement out;
  out.T = initial;
  out.used = static_cast<int>(used.size());
  Normal n;
  Accumulate(out.T, P, Q, w, used, camera, 1.0, &n);  // every point of `used` is in front
  double lambda = 1e-6;  // Levenberg-Marquardt damping, relative to diag(H)
  bool converged = false;
  for (int it = 0; it < max_iterations && !converged; ++it) {
    bool accepted = false;
    for (int attempt = 0; attempt < 8 && !accepted; ++attempt) {
      Matrix6 A = n.H;
      A.diagonal() *= 1.0 + lambda;
      const Eigen::LDLT<Matrix6> ldlt(A);
      if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) {
        return FailedPreconditionError("stereo refinement: degenerate correspondences");
      }
      const Vector6 delta = -ldlt.solve(n.g);
      if (!delta.allFinite()) {
        return FailedPreconditionError("stereo refinement: degenerate correspondences");
      }
      const SE3 candidate = SE3::Exp(delta) * out.T;
      Normal next;
      if (Accumulate(candidate, P, Q, w, used, camera, 1.0, &next) && next.cost <= n.cost) {
        out.T = candidate;
        n = next;
        lambda = std::max(lambda * 0.1, 1e-12);
        accepted = true;
        ++out.iterations;
        converged = delta.norm() < 1e-10;
      } else {
        lambda *= 10;
      }
    }
    if (!accepted) break;  // no step lowers the cost: at the minimum to numerical precision
  }

  // Covariance with weights of mean 1, so that it does not depend on their overall scale.
  const double k = static_cast<double>(used.size());
  Normal unit;
  Accumulate(out.T, P, Q, w, used, camera, k / w_sum, &unit);
  out.rms_px = std::sqrt(n.cost / w_sum);
  const double dof = std::max(1.0, 3.0 * k - 6.0);
  const double sigma2 = unit.cost / dof;
  const Eigen::LDLT<Matrix6> ldlt(unit.H);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive() ||
      ldlt.vectorD().minCoeff() <= 1e-12 * ldlt.vectorD().maxCoeff()) {
    return FailedPreconditionError("stereo refinement: degenerate correspondences");
  }
  out.covariance = sigma2 * ldlt.solve(Matrix6::Identity());
  // t' = t + rho - t x phi for T' = exp(delta) T.
  Eigen::Matrix<double, 3, 6> A;
  A.leftCols<3>().setIdentity();
  A.rightCols<3>() = -Hat(out.T.translation());
  const Eigen::Matrix3d cov_t = A * out.covariance * A.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov_t);
  out.translation_sigma = std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff()));
  return out;
}

}  // namespace noctua
