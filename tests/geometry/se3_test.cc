#include "core/geometry/se3.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "tests/geometry/test_util.h"

namespace noctua {
namespace {

using testing::RandomRotation;
using testing::RandomTransform;

TEST(So3Test, ExpMatchesEigenAngleAxis) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    Eigen::Vector3d phi(n(rng), n(rng), n(rng));
    phi *= (i % 2 ? 1e-7 : 1.0);  // exercise the small-angle branch too
    const Eigen::Matrix3d expected =
        phi.norm() > 0 ? Eigen::AngleAxisd(phi.norm(), phi.normalized()).toRotationMatrix()
                       : Eigen::Matrix3d::Identity();
    EXPECT_LT((So3Exp(phi) - expected).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(So3Test, LogInvertsExpIncludingNearPi) {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (double angle : {1e-9, 1e-4, 0.3, 1.0, 2.5, M_PI - 1e-6, M_PI - 1e-3}) {
    for (int i = 0; i < 20; ++i) {
      const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      const Eigen::Vector3d phi = angle * axis;
      EXPECT_LT((So3Log(So3Exp(phi)) - phi).norm(), 1e-9 * std::max(1.0, angle)) << angle;
    }
  }
}

TEST(So3Test, LeftJacobianInverseIsInverse) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (double angle : {0.0, 1e-7, 0.5, 2.0, 3.1}) {
    const Eigen::Vector3d phi = angle * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const Eigen::Matrix3d prod = So3LeftJacobian(phi) * So3LeftJacobianInverse(phi);
    EXPECT_LT((prod - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-10) << angle;
  }
}

TEST(So3Test, LeftJacobianMatchesNumericalIntegral) {
  // J(phi) = integral_0^1 exp(a phi^) da, evaluated by Simpson's rule.
  const Eigen::Vector3d phi(0.4, -1.1, 0.7);
  const int n = 2000;
  Eigen::Matrix3d integral = Eigen::Matrix3d::Zero();
  for (int k = 0; k <= n; ++k) {
    const double a = static_cast<double>(k) / n;
    const double w = (k == 0 || k == n) ? 1 : (k % 2 ? 4 : 2);
    integral += w * So3Exp(a * phi);
  }
  integral /= 3.0 * n;
  EXPECT_LT((integral - So3LeftJacobian(phi)).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(Se3Test, ExpLogRoundTrip) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    Vector6d xi;
    for (int k = 0; k < 6; ++k) xi(k) = n(rng);
    if (xi.tail<3>().norm() > 3.0) xi.tail<3>() *= 3.0 / xi.tail<3>().norm();
    EXPECT_LT((SE3::Exp(xi).Log() - xi).norm(), 1e-9);
  }
}

TEST(Se3Test, ComposeInverseAndMatrixAgree) {
  std::mt19937_64 rng(5);
  for (int i = 0; i < 50; ++i) {
    const SE3 a = RandomTransform(rng), b = RandomTransform(rng);
    const Eigen::Matrix4d ab = a.Matrix() * b.Matrix();
    EXPECT_LT(((a * b).Matrix() - ab).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT(((a * a.Inverse()).Matrix() - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(),
              1e-12);
    EXPECT_LT((a.Inverse().Matrix() - a.Matrix().inverse()).cwiseAbs().maxCoeff(), 1e-12);
    const Eigen::Vector3d p(1.0, -2.0, 3.0);
    EXPECT_LT(((a * p) - (a.Matrix() * p.homogeneous()).head<3>()).norm(), 1e-12);
  }
}

TEST(Se3Test, RowMajorAndQuaternionRoundTrip) {
  std::mt19937_64 rng(6);
  for (int i = 0; i < 50; ++i) {
    const SE3 T = RandomTransform(rng);
    StatusOr<SE3> back = SE3::FromRowMajor(T.RowMajor());
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_LT((back->Matrix() - T.Matrix()).cwiseAbs().maxCoeff(), 1e-12);
    const SE3 q = SE3::FromQuaternion(T.Quaternion(), T.translation());
    EXPECT_LT((q.Matrix() - T.Matrix()).cwiseAbs().maxCoeff(), 1e-12);
  }
  // Row-major means element (0, 3) is the x translation.
  const SE3 t(Eigen::Matrix3d::Identity(), Eigen::Vector3d(7, 8, 9));
  EXPECT_EQ(t.RowMajor()[3], 7);
  EXPECT_EQ(t.RowMajor()[7], 8);
  EXPECT_EQ(t.RowMajor()[11], 9);
}

TEST(Se3Test, RollPitchYawConvention) {
  // C = Rz(yaw) Ry(pitch) Rx(roll): compare with explicit elementary matrices.
  const double r = 0.1, p = -0.4, y = 2.0;
  Eigen::Matrix3d Rx, Ry, Rz;
  Rx << 1, 0, 0, 0, std::cos(r), -std::sin(r), 0, std::sin(r), std::cos(r);
  Ry << std::cos(p), 0, std::sin(p), 0, 1, 0, -std::sin(p), 0, std::cos(p);
  Rz << std::cos(y), -std::sin(y), 0, std::sin(y), std::cos(y), 0, 0, 0, 1;
  const Eigen::Matrix3d C = RotationFromRollPitchYaw(r, p, y);
  EXPECT_LT((C - Rz * Ry * Rx).cwiseAbs().maxCoeff(), 1e-14);
  const Eigen::Vector3d rpy = RollPitchYawFromRotation(C);
  EXPECT_NEAR(rpy.x(), r, 1e-12);
  EXPECT_NEAR(rpy.y(), p, 1e-12);
  EXPECT_NEAR(rpy.z(), y, 1e-12);
}

TEST(Se3Test, FromMatrixRejectsNonRigid) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M(0, 0) = 2.0;  // scaling
  StatusOr<SE3> s = SE3::FromMatrix(M);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("not a rotation"), std::string::npos);

  M = Eigen::Matrix4d::Identity();
  M(0, 0) = -1.0;  // reflection: orthogonal but det = -1
  EXPECT_FALSE(SE3::FromMatrix(M).ok());

  M = Eigen::Matrix4d::Identity();
  M(3, 0) = 0.5;
  s = SE3::FromMatrix(M);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("bottom row"), std::string::npos);

  M = Eigen::Matrix4d::Identity();
  M(1, 3) = std::nan("");
  EXPECT_FALSE(SE3::FromMatrix(M).ok());
}

TEST(Se3Test, RotationAngleBetween) {
  const SE3 a(So3Exp(Eigen::Vector3d(0, 0, 0.3)), Eigen::Vector3d::Zero());
  const SE3 b(So3Exp(Eigen::Vector3d(0, 0, -0.2)), Eigen::Vector3d(3, 4, 0));
  EXPECT_NEAR(SE3::RotationAngle(a, b), 0.5, 1e-12);
  EXPECT_NEAR(SE3::TranslationDistance(a, b), 5.0, 1e-12);
}

}  // namespace
}  // namespace noctua
