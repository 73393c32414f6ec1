#include "core/geometry/ransac.h"

#include <random>

#include <gtest/gtest.h>

#include "core/geometry/svd_pose.h"
#include "tests/geometry/test_util.h"

namespace noctua {
namespace {

using testing::Apply;
using testing::RandomPoints;
using testing::RandomTransform;

struct Problem {
  SE3 T;
  Eigen::Matrix3Xd P, Q;
  Eigen::VectorXd w;
  std::vector<uint8_t> outlier;
};

// Inliers: T p + Gaussian noise. Outliers: displaced by 5 to 20 m in a random direction, so
// that none of them falls inside the 4 m tolerance by chance.
Problem MakeProblem(uint64_t seed, int n, double outlier_fraction, double noise) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, noise), dir(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  Problem p;
  p.T = RandomTransform(rng, 3.0);
  p.P = RandomPoints(rng, n, 15.0);
  p.Q = Apply(p.T, p.P);
  p.w = Eigen::VectorXd::Ones(n);
  p.outlier.assign(static_cast<size_t>(n), 0);
  const int n_out = static_cast<int>(outlier_fraction * n);
  for (int i = 0; i < n; ++i) {
    if (i < n_out) {
      p.outlier[static_cast<size_t>(i)] = 1;
      const Eigen::Vector3d d = Eigen::Vector3d(dir(rng), dir(rng), dir(rng)).normalized();
      p.Q.col(i) += (5.0 + 15.0 * uni(rng)) * d;
    } else {
      for (int k = 0; k < 3; ++k) p.Q(k, i) += gauss(rng);
    }
  }
  return p;
}

TEST(RansacTest, FiftyPercentOutliersRecoversPoseAndMarksOutliers) {
  for (uint64_t seed = 0; seed < 20; ++seed) {
    const Problem p = MakeProblem(100 + seed, 200, 0.5, 0.05);
    RansacOptions opt;
    opt.seed = static_cast<int64_t>(seed);
    StatusOr<RansacResult> r = RunRansac(p.P, p.Q, p.w, opt);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_TRUE(r->ok()) << "seed " << seed << ": " << RansacOutcomeName(r->outcome);
    // Exactly the true inliers are marked.
    for (size_t i = 0; i < p.outlier.size(); ++i) {
      EXPECT_EQ(r->inlier_mask[i], p.outlier[i] ? 0 : 1) << "seed " << seed << " point " << i;
    }
    EXPECT_EQ(r->num_inliers, 100);
    // The pose is the least-squares fit on the true inliers (the noise level), computed
    // independently here.
    Eigen::VectorXd w_in(p.w.size());
    for (Eigen::Index i = 0; i < w_in.size(); ++i) w_in(i) = p.outlier[static_cast<size_t>(i)] ? 0 : 1;
    StatusOr<SE3> oracle = WeightedSvdPose(p.P, p.Q, w_in);
    ASSERT_TRUE(oracle.ok());
    EXPECT_LT((r->T.Matrix() - oracle->Matrix()).cwiseAbs().maxCoeff(), 1e-9);
    // And that is within a few noise standard errors of the truth.
    EXPECT_LT(SE3::TranslationDistance(r->T, p.T), 0.05);
    EXPECT_LT(SE3::RotationAngle(r->T, p.T), 0.005);
  }
}

TEST(RansacTest, OnlyOutliersReportsFailureNotAPose) {
  std::mt19937_64 rng(21);
  const int n = 150;
  const Eigen::Matrix3Xd P = RandomPoints(rng, n, 20.0), Q = RandomPoints(rng, n, 20.0);
  StatusOr<RansacResult> r = RunRansac(P, Q, Eigen::VectorXd::Ones(n), RansacOptions{});
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->ok());
  EXPECT_EQ(r->outcome, RansacOutcome::kTooFewInliers);
  EXPECT_LT(r->num_inliers, RansacOptions{}.min_inliers);
  EXPECT_TRUE(r->T.Matrix().isIdentity());
  for (uint8_t m : r->inlier_mask) EXPECT_EQ(m, 0);
  EXPECT_EQ(r->iterations, RansacOptions{}.max_iterations);  // it tried hard before giving up
}

TEST(RansacTest, SeededAndReproducible) {
  const Problem p = MakeProblem(31, 120, 0.6, 0.1);
  RansacOptions opt;
  opt.seed = 77;
  StatusOr<RansacResult> a = RunRansac(p.P, p.Q, p.w, opt);
  StatusOr<RansacResult> b = RunRansac(p.P, p.Q, p.w, opt);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->iterations, b->iterations);
  EXPECT_EQ(a->inlier_mask, b->inlier_mask);
  EXPECT_EQ(a->T.Matrix(), b->T.Matrix());  // bit-identical
}

TEST(RansacTest, ZeroWeightPointsAreNeverInliers) {
  Problem p = MakeProblem(41, 60, 0.0, 0.01);
  p.w(3) = 0;
  p.w(10) = 0;
  StatusOr<RansacResult> r = RunRansac(p.P, p.Q, p.w, RansacOptions{});
  ASSERT_TRUE(r.ok() && r->ok());
  EXPECT_EQ(r->num_candidates, 58);
  EXPECT_EQ(r->inlier_mask[3], 0);
  EXPECT_EQ(r->inlier_mask[10], 0);
  EXPECT_EQ(r->num_inliers, 58);
}

TEST(RansacTest, TooFewPointsAndDegenerateSamples) {
  const Problem small = MakeProblem(51, 5, 0.0, 0.01);
  StatusOr<RansacResult> r = RunRansac(small.P, small.Q, small.w, RansacOptions{});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->outcome, RansacOutcome::kTooFewPoints);

  Eigen::Matrix3Xd line(3, 30);
  for (int i = 0; i < 30; ++i) line.col(i) = Eigen::Vector3d(0.5, -1, 2) * i;
  r = RunRansac(line, line, Eigen::VectorXd::Ones(30), RansacOptions{});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->outcome, RansacOutcome::kDegenerate);
  EXPECT_FALSE(r->ok());
}

TEST(RansacTest, RejectsMalformedInputAndOptions) {
  const Problem p = MakeProblem(61, 20, 0.0, 0.01);
  EXPECT_EQ(RunRansac(p.P, p.Q.leftCols(19), p.w, RansacOptions{}).status().code(),
            StatusCode::kInvalidArgument);
  Eigen::Matrix3Xd bad = p.Q;
  bad(1, 4) = std::nan("");
  EXPECT_EQ(RunRansac(p.P, bad, p.w, RansacOptions{}).status().code(),
            StatusCode::kInvalidArgument);
  RansacOptions opt;
  opt.sample_size = 2;
  Status s = RunRansac(p.P, p.Q, p.w, opt).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("ransac.sample_size"), std::string::npos);
  opt = RansacOptions{};
  opt.inlier_threshold = -1;
  EXPECT_NE(RunRansac(p.P, p.Q, p.w, opt).status().message().find("ransac.inlier_threshold"),
            std::string::npos);
}

TEST(RansacTest, AdaptiveBeatsTheFixedPublicBudgetAtHighOutlierRates) {
  // At 60% outliers a 6-point sample is clean with probability 0.4^6 = 4e-3: 15 fixed
  // iterations find one 6% of the time; the adaptive count keeps drawing up to its bound.
  int adaptive_ok = 0, public_ok = 0;
  for (uint64_t seed = 0; seed < 10; ++seed) {
    const Problem p = MakeProblem(200 + seed, 100, 0.6, 0.05);
    RansacOptions adaptive;
    adaptive.seed = static_cast<int64_t>(seed);
    adaptive.max_iterations = 5000;
    RansacOptions fixed = adaptive;
    fixed.adaptive = false;
    fixed.local_refinement = false;
    fixed.refit_rounds = 1;
    StatusOr<RansacResult> a = RunRansac(p.P, p.Q, p.w, adaptive);
    StatusOr<RansacResult> f = RunRansac(p.P, p.Q, p.w, fixed);
    ASSERT_TRUE(a.ok() && f.ok());
    if (a->ok() && SE3::TranslationDistance(a->T, p.T) < 0.05) ++adaptive_ok;
    if (f->ok() && SE3::TranslationDistance(f->T, p.T) < 0.05) ++public_ok;
  }
  EXPECT_EQ(adaptive_ok, 10);
  EXPECT_LT(public_ok, adaptive_ok);
}

}  // namespace
}  // namespace noctua
