#include "core/geometry/svd_pose.h"

#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "tests/geometry/test_util.h"

namespace noctua {
namespace {

using testing::Apply;
using testing::RandomPoints;
using testing::RandomTransform;

TEST(SvdPoseTest, RecoversRandomTransformsFromNoiselessPoints) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> uw(0.1, 3.0);
  for (int trial = 0; trial < 100; ++trial) {
    const SE3 T = RandomTransform(rng, 20.0);
    const int n = 3 + trial % 50;
    const Eigen::Matrix3Xd P = RandomPoints(rng, n);
    Eigen::VectorXd w(n);
    for (int i = 0; i < n; ++i) w(i) = uw(rng);
    StatusOr<SE3> est = WeightedSvdPose(P, Apply(T, P), w);
    ASSERT_TRUE(est.ok()) << est.status();
    EXPECT_LT((est->Matrix() - T.Matrix()).cwiseAbs().maxCoeff(), 1e-9) << "trial " << trial;
  }
}

TEST(SvdPoseTest, AgreesWithEigenUmeyamaOnUnweightedNoisyInput) {
  std::mt19937_64 rng(12);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (int trial = 0; trial < 30; ++trial) {
    const SE3 T = RandomTransform(rng);
    const int n = 40;
    const Eigen::Matrix3Xd P = RandomPoints(rng, n);
    Eigen::Matrix3Xd Q = Apply(T, P);
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) Q(k, i) += noise(rng);
    const Eigen::Matrix4d expected = Eigen::umeyama(P, Q, /*with_scaling=*/false);
    StatusOr<SE3> est = WeightedSvdPose(P, Q, Eigen::VectorXd::Ones(n));
    ASSERT_TRUE(est.ok());
    EXPECT_LT((est->Matrix() - expected).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST(SvdPoseTest, WeightTwoEqualsDuplicatedPoint) {
  std::mt19937_64 rng(13);
  std::normal_distribution<double> noise(0.0, 0.2);
  const SE3 T = RandomTransform(rng);
  const int n = 12;
  const Eigen::Matrix3Xd P = RandomPoints(rng, n);
  Eigen::Matrix3Xd Q = Apply(T, P);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) Q(k, i) += noise(rng);  // noise, so the weight matters
  Eigen::VectorXd w = Eigen::VectorXd::Ones(n);
  w(4) = 2.0;
  Eigen::Matrix3Xd P2(3, n + 1), Q2(3, n + 1);
  P2 << P, P.col(4);
  Q2 << Q, Q.col(4);
  StatusOr<SE3> weighted = WeightedSvdPose(P, Q, w);
  StatusOr<SE3> duplicated = WeightedSvdPose(P2, Q2, Eigen::VectorXd::Ones(n + 1));
  ASSERT_TRUE(weighted.ok() && duplicated.ok());
  EXPECT_LT((weighted->Matrix() - duplicated->Matrix()).cwiseAbs().maxCoeff(), 1e-12);
  // And the weight does change the answer (the test is not vacuous).
  StatusOr<SE3> unweighted = WeightedSvdPose(P, Q, Eigen::VectorXd::Ones(n));
  EXPECT_GT((weighted->Matrix() - unweighted->Matrix()).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(SvdPoseTest, ReflectionCaseStillYieldsARotation) {
  // Target = mirror image of the source: the unconstrained orthogonal solution is a
  // reflection (det -1); the determinant fix must return a proper rotation.
  std::mt19937_64 rng(14);
  const int n = 20;
  const Eigen::Matrix3Xd P = RandomPoints(rng, n);
  Eigen::Matrix3Xd Q = P;
  Q.row(0) *= -1.0;
  StatusOr<SE3> est = WeightedSvdPose(P, Q, Eigen::VectorXd::Ones(n));
  ASSERT_TRUE(est.ok());
  const Eigen::Matrix3d& R = est->rotation();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  // The naive solution really is a reflection here.
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  const Eigen::Vector3d pb = P.rowwise().mean(), qb = Q.rowwise().mean();
  for (int i = 0; i < n; ++i) H += (Q.col(i) - qb) * (P.col(i) - pb).transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  EXPECT_NEAR((svd.matrixU() * svd.matrixV().transpose()).determinant(), -1.0, 1e-9);
}

TEST(SvdPoseTest, PlanarPointsAreFine) {
  std::mt19937_64 rng(15);
  const SE3 T = RandomTransform(rng);
  Eigen::Matrix3Xd P = RandomPoints(rng, 10);
  P.row(2).setConstant(4.0);  // all on z = 4
  StatusOr<SE3> est = WeightedSvdPose(P, Apply(T, P), Eigen::VectorXd::Ones(10));
  ASSERT_TRUE(est.ok());
  EXPECT_LT((est->Matrix() - T.Matrix()).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(SvdPoseTest, RejectsBadInput) {
  std::mt19937_64 rng(16);
  const Eigen::Matrix3Xd P = RandomPoints(rng, 5);
  EXPECT_EQ(WeightedSvdPose(P, RandomPoints(rng, 4), Eigen::VectorXd::Ones(5)).status().code(),
            StatusCode::kInvalidArgument);
  Eigen::VectorXd w = Eigen::VectorXd::Ones(5);
  w(2) = -1;
  EXPECT_EQ(WeightedSvdPose(P, P, w).status().code(), StatusCode::kInvalidArgument);
  w(2) = std::nan("");
  EXPECT_EQ(WeightedSvdPose(P, P, w).status().code(), StatusCode::kInvalidArgument);
  // Only two points carry weight.
  w = Eigen::VectorXd::Zero(5);
  w(0) = w(1) = 1;
  EXPECT_EQ(WeightedSvdPose(P, P, w).status().code(), StatusCode::kFailedPrecondition);
  // Collinear points leave the rotation about their line undetermined.
  Eigen::Matrix3Xd L(3, 5);
  for (int i = 0; i < 5; ++i) L.col(i) = Eigen::Vector3d(1, 2, 3) * i;
  EXPECT_EQ(WeightedSvdPose(L, L, Eigen::VectorXd::Ones(5)).status().code(),
            StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace noctua
