#include "core/geometry/svd_pose_torch.h"

#include <random>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "core/geometry/svd_pose.h"
#include "tests/geometry/test_util.h"

namespace noctua {
namespace {

using testing::Apply;
using testing::RandomPoints;
using testing::RandomTransform;

at::Tensor ToTensor(const Eigen::Matrix3Xd& m) {  // (N, 3) double
  at::Tensor t = at::empty({m.cols(), 3}, at::kDouble);
  auto a = t.accessor<double, 2>();
  for (Eigen::Index i = 0; i < m.cols(); ++i)
    for (int k = 0; k < 3; ++k) a[i][k] = m(k, i);
  return t;
}

TEST(SvdPoseTorchTest, BatchedMatchesEigenPerElement) {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> noise(0, 0.1);
  std::uniform_real_distribution<double> uw(0.2, 2.0);
  const int B = 4, N = 30;
  std::vector<at::Tensor> ps, qs, ws;
  std::vector<SE3> expected;
  for (int b = 0; b < B; ++b) {
    const SE3 T = RandomTransform(rng);
    const Eigen::Matrix3Xd P = RandomPoints(rng, N);
    Eigen::Matrix3Xd Q = Apply(T, P);
    for (int i = 0; i < N; ++i)
      for (int k = 0; k < 3; ++k) Q(k, i) += noise(rng);
    Eigen::VectorXd w(N);
    for (int i = 0; i < N; ++i) w(i) = uw(rng);
    expected.push_back(*WeightedSvdPose(P, Q, w));
    ps.push_back(ToTensor(P));
    qs.push_back(ToTensor(Q));
    ws.push_back(at::from_blob(w.data(), {N}, at::kDouble).clone());
  }
  StatusOr<BatchedPose> pose = WeightedSvdPoseBatched(at::stack(ps), at::stack(qs), at::stack(ws));
  ASSERT_TRUE(pose.ok()) << pose.status();
  for (int b = 0; b < B; ++b) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(pose->rotation[b][r][c].item<double>(), expected[b].rotation()(r, c), 1e-10);
      }
      EXPECT_NEAR(pose->translation[b][r].item<double>(), expected[b].translation()(r), 1e-10);
    }
  }
}

TEST(SvdPoseTorchTest, ReflectionCaseYieldsRotation) {
  std::mt19937_64 rng(2);
  const Eigen::Matrix3Xd P = RandomPoints(rng, 15);
  Eigen::Matrix3Xd Q = P;
  Q.row(1) *= -1.0;
  StatusOr<BatchedPose> pose = WeightedSvdPoseBatched(
      ToTensor(P).unsqueeze(0), ToTensor(Q).unsqueeze(0), at::ones({1, 15}, at::kDouble));
  ASSERT_TRUE(pose.ok());
  EXPECT_NEAR(at::linalg_det(pose->rotation).item<double>(), 1.0, 1e-10);
}

// Scalar test function of the pose: a fixed random linear functional of R and t.
at::Tensor Functional(const BatchedPose& p, const at::Tensor& a, const at::Tensor& b) {
  return (p.rotation * a).sum() + (p.translation * b).sum();
}

TEST(SvdPoseTorchTest, GradientsMatchCentralFiniteDifferences) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0, 0.2);
  const int N = 12;
  const SE3 T = RandomTransform(rng);
  const Eigen::Matrix3Xd P = RandomPoints(rng, N);
  Eigen::Matrix3Xd Q = Apply(T, P);
  for (int i = 0; i < N; ++i)
    for (int k = 0; k < 3; ++k) Q(k, i) += noise(rng);
  at::Tensor src = ToTensor(P).unsqueeze(0).requires_grad_(true);
  at::Tensor tgt = ToTensor(Q).unsqueeze(0).requires_grad_(true);
  at::Tensor w = (at::rand({1, N}, at::kDouble) + 0.5).requires_grad_(true);
  at::manual_seed(0);
  const at::Tensor a = at::randn({1, 3, 3}, at::kDouble), b = at::randn({1, 3}, at::kDouble);

  Functional(*WeightedSvdPoseBatched(src, tgt, w), a, b).backward();
  const double h = 1e-6;
  for (at::Tensor* x : {&src, &tgt, &w}) {
    at::Tensor analytic = x->grad().clone();
    at::Tensor flat = x->detach().clone().reshape({-1});
    for (int64_t i = 0; i < flat.numel(); ++i) {
      auto eval = [&](double delta) {
        at::Tensor moved = flat.clone();
        moved[i] += delta;
        at::Tensor xs = moved.reshape(x->sizes());
        at::Tensor s = x == &src ? xs : src.detach();
        at::Tensor t = x == &tgt ? xs : tgt.detach();
        at::Tensor ww = x == &w ? xs : w.detach();
        return Functional(*WeightedSvdPoseBatched(s, t, ww), a, b).item<double>();
      };
      const double numeric = (eval(h) - eval(-h)) / (2 * h);
      EXPECT_NEAR(analytic.reshape({-1})[i].item<double>(), numeric,
                  1e-6 * std::max(1.0, std::abs(numeric)))
          << "element " << i;
    }
  }
}

TEST(SvdPoseTorchTest, RejectsMismatchedShapes) {
  at::Tensor p = at::zeros({2, 5, 3}, at::kDouble);
  EXPECT_FALSE(WeightedSvdPoseBatched(p, at::zeros({2, 4, 3}, at::kDouble),
                                      at::ones({2, 5}, at::kDouble))
                   .ok());
  EXPECT_FALSE(WeightedSvdPoseBatched(p, p, at::ones({2, 4}, at::kDouble)).ok());
  EXPECT_FALSE(WeightedSvdPoseBatched(p, p, at::ones({2, 5}, at::kFloat)).ok());
}

}  // namespace
}  // namespace noctua
