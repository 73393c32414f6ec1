#include "core/geometry/se3.h"

#include <cmath>

#include <Eigen/SVD>
#include <fmt/format.h>

namespace noctua {
namespace {
// Below this angle the closed forms lose digits to cancellation; Taylor series take over.
constexpr double kSmallAngle = 1e-5;
}  // namespace

Eigen::Matrix3d Hat(const Eigen::Vector3d& a) {
  Eigen::Matrix3d m;
  m << 0, -a.z(), a.y(),  //
      a.z(), 0, -a.x(),   //
      -a.y(), a.x(), 0;
  return m;
}

Eigen::Matrix3d So3Exp(const Eigen::Vector3d& phi) {
  const double theta = phi.norm();
  const Eigen::Matrix3d K = Hat(phi);
  double a, b;  // C = I + a K + b K^2
  if (theta < kSmallAngle) {
    const double t2 = theta * theta;
    a = 1.0 - t2 / 6.0;
    b = 0.5 - t2 / 24.0;
  } else {
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / (theta * theta);
  }
  return Eigen::Matrix3d::Identity() + a * K + b * K * K;
}

Eigen::Vector3d So3Log(const Eigen::Matrix3d& C) {
  // Through the quaternion: numerically robust at 0 and at pi alike.
  Eigen::Quaterniond q(C);
  q.normalize();
  if (q.w() < 0) q.coeffs() *= -1.0;
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) return 2.0 * v / q.w();  // w ~ 1 here
  const double angle = 2.0 * std::atan2(s, q.w());
  return angle * v / s;
}

Eigen::Matrix3d So3LeftJacobian(const Eigen::Vector3d& phi) {
  const double theta = phi.norm();
  const Eigen::Matrix3d K = Hat(phi);
  double a, b;  // J = I + a K + b K^2
  if (theta < kSmallAngle) {
    const double t2 = theta * theta;
    a = 0.5 - t2 / 24.0;
    b = 1.0 / 6.0 - t2 / 120.0;
  } else {
    const double t2 = theta * theta;
    a = (1.0 - std::cos(theta)) / t2;
    b = (theta - std::sin(theta)) / (t2 * theta);
  }
  return Eigen::Matrix3d::Identity() + a * K + b * K * K;
}

Eigen::Matrix3d So3LeftJacobianInverse(const Eigen::Vector3d& phi) {
  const double theta = phi.norm();
  const Eigen::Matrix3d K = Hat(phi);
  double b;  // J^-1 = I - K/2 + b K^2
  if (theta < kSmallAngle) {
    b = 1.0 / 12.0 + theta * theta / 720.0;
  } else {
    // 1/theta^2 - cot(theta/2) / (2 theta): finite all the way to theta = pi.
    b = 1.0 / (theta * theta) - 1.0 / (2.0 * theta * std::tan(0.5 * theta));
  }
  return Eigen::Matrix3d::Identity() - 0.5 * K + b * K * K;
}

Eigen::Matrix3d RotationFromRollPitchYaw(double roll, double pitch, double yaw) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Eigen::Vector3d RollPitchYawFromRotation(const Eigen::Matrix3d& C) {
  const double pitch = std::asin(std::clamp(-C(2, 0), -1.0, 1.0));
  const double roll = std::atan2(C(2, 1), C(2, 2));
  const double yaw = std::atan2(C(1, 0), C(0, 0));
  return {roll, pitch, yaw};
}

SE3 SE3::Exp(const Vector6d& xi) {
  const Eigen::Vector3d rho = xi.head<3>();
  const Eigen::Vector3d phi = xi.tail<3>();
  return SE3(So3Exp(phi), So3LeftJacobian(phi) * rho);
}

Vector6d SE3::Log() const {
  Vector6d xi;
  const Eigen::Vector3d phi = So3Log(R_);
  xi.head<3>() = So3LeftJacobianInverse(phi) * t_;
  xi.tail<3>() = phi;
  return xi;
}

StatusOr<SE3> SE3::FromMatrix(const Eigen::Matrix4d& M, double tolerance) {
  if (!M.allFinite()) return InvalidArgumentError("transform has non-finite entries");
  if (std::abs(M(3, 0)) > tolerance || std::abs(M(3, 1)) > tolerance ||
      std::abs(M(3, 2)) > tolerance || std::abs(M(3, 3) - 1.0) > tolerance) {
    return InvalidArgumentError(fmt::format("transform bottom row is [{} {} {} {}], not [0 0 0 1]",
                                            M(3, 0), M(3, 1), M(3, 2), M(3, 3)));
  }
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  const double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = R.determinant();
  if (orth > tolerance || std::abs(det - 1.0) > tolerance) {
    return InvalidArgumentError(fmt::format(
        "transform rotation block is not a rotation (|R^T R - I| = {:.3g}, det = {:.6g})", orth,
        det));
  }
  // Project onto SO(3) so that errors within the tolerance do not accumulate on composition.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return SE3(svd.matrixU() * svd.matrixV().transpose(), M.topRightCorner<3, 1>());
}

StatusOr<SE3> SE3::FromRowMajor(const std::array<double, 16>& m, double tolerance) {
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = m[static_cast<size_t>(4 * r + c)];
  return FromMatrix(M, tolerance);
}

SE3 SE3::FromQuaternion(const Eigen::Quaterniond& q, const Eigen::Vector3d& t) {
  return SE3(q.normalized().toRotationMatrix(), t);
}

Eigen::Matrix4d SE3::Matrix() const {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M.topLeftCorner<3, 3>() = R_;
  M.topRightCorner<3, 1>() = t_;
  return M;
}

std::array<double, 16> SE3::RowMajor() const {
  const Eigen::Matrix4d M = Matrix();
  std::array<double, 16> out{};
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out[static_cast<size_t>(4 * r + c)] = M(r, c);
  return out;
}

double SE3::RotationAngle(const SE3& a, const SE3& b) {
  return So3Log(a.R_.transpose() * b.R_).norm();
}

std::string SE3::DebugString() const {
  const Eigen::Vector3d rpy = RollPitchYaw();
  return fmt::format("t=[{:.6f} {:.6f} {:.6f}] rpy_deg=[{:.4f} {:.4f} {:.4f}]", t_.x(), t_.y(),
                     t_.z(), rpy.x() * 180.0 / M_PI, rpy.y() * 180.0 / M_PI,
                     rpy.z() * 180.0 / M_PI);
}

}  // namespace noctua
