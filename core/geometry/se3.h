// Rotations and rigid transforms in double precision (Eigen), for inference and for checking
// the batched torch versions.
//
// Tangent vectors are ordered xi = [rho; phi] (translation part first, then rotation), the
// convention of Barfoot's "State Estimation for Robotics": T = exp(xi^), with
// exp(xi^) = [[C, J rho], [0, 1]], C = exp(phi^) and J the left Jacobian of SO(3).
// Roll-pitch-yaw are the angles of C = Rz(yaw) Ry(pitch) Rx(roll).
// Thread-safety: value types; all functions are pure.
#ifndef NOCTUA_CORE_GEOMETRY_SE3_H_
#define NOCTUA_CORE_GEOMETRY_SE3_H_

#include <array>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/util/status.h"

namespace noctua {

using Vector6d = Eigen::Matrix<double, 6, 1>;

// Skew-symmetric matrix: Hat(a) * b == a.cross(b).
Eigen::Matrix3d Hat(const Eigen::Vector3d& a);

// SO(3) exponential and logarithm. Log returns phi with |phi| <= pi, exact near 0 and pi.
Eigen::Matrix3d So3Exp(const Eigen::Vector3d& phi);
Eigen::Vector3d So3Log(const Eigen::Matrix3d& C);
// Left Jacobian of SO(3) and its inverse.
Eigen::Matrix3d So3LeftJacobian(const Eigen::Vector3d& phi);
Eigen::Matrix3d So3LeftJacobianInverse(const Eigen::Vector3d& phi);

// C = Rz(yaw) Ry(pitch) Rx(roll), and back (pitch in [-pi/2, pi/2]).
Eigen::Matrix3d RotationFromRollPitchYaw(double roll, double pitch, double yaw);
Eigen::Vector3d RollPitchYawFromRotation(const Eigen::Matrix3d& C);

// A proper rigid transform p' = R p + t.
class SE3 {
 public:
  SE3() : R_(Eigen::Matrix3d::Identity()), t_(Eigen::Vector3d::Zero()) {}
  // R must be a rotation; use FromMatrix to check untrusted input.
  SE3(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) : R_(R), t_(t) {}

  static SE3 Identity() { return SE3(); }
  static SE3 Exp(const Vector6d& xi);
  // From a 4 x 4 matrix. INVALID_ARGUMENT naming the problem when it has non-finite entries,
  // a bottom row other than [0 0 0 1], or a block that is not a rotation within `tolerance`
  // (|R^T R - I| and |det R - 1|). The rotation is re-orthonormalised on success.
  static StatusOr<SE3> FromMatrix(const Eigen::Matrix4d& M, double tolerance = 1e-6);
  // Row-major 16 numbers, as the transforms files and the protos store them.
  static StatusOr<SE3> FromRowMajor(const std::array<double, 16>& m, double tolerance = 1e-6);
  static SE3 FromQuaternion(const Eigen::Quaterniond& q, const Eigen::Vector3d& t);

  const Eigen::Matrix3d& rotation() const { return R_; }
  const Eigen::Vector3d& translation() const { return t_; }

  Vector6d Log() const;
  SE3 Inverse() const { return SE3(R_.transpose(), -(R_.transpose() * t_)); }
  Eigen::Matrix4d Matrix() const;
  std::array<double, 16> RowMajor() const;
  Eigen::Quaterniond Quaternion() const { return Eigen::Quaterniond(R_).normalized(); }
  Eigen::Vector3d RollPitchYaw() const { return RollPitchYawFromRotation(R_); }

  SE3 operator*(const SE3& other) const { return SE3(R_ * other.R_, R_ * other.t_ + t_); }
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return R_ * p + t_; }

  // Rotation angle (rad) and translation distance between two transforms.
  static double RotationAngle(const SE3& a, const SE3& b);
  static double TranslationDistance(const SE3& a, const SE3& b) {
    return (a.t_ - b.t_).norm();
  }

  std::string DebugString() const;

 private:
  Eigen::Matrix3d R_;
  Eigen::Vector3d t_;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_GEOMETRY_SE3_H_
