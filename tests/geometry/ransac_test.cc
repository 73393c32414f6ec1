#include "core/geometry/ransac.h"

#include <random>

#include <gtest/gtest.h>

#include "core/geometry/stereo_camera.h"
#include "core/geometry/svd_pose.h"
#include "core/util/cancellation.h"
#include "tests/geometry/test_util.h"

namespace noctua {
namespace {

using testing::Apply;
using testing::RandomPoints;
using testing::RandomTransform;

// The problems below perturb points in 3D: the public code's metric, 3D error in metres.
RansacOptions Euclidean() {
  RansacOptions o;
  o.inlier_metric = "euclidean";
  return o;
}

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
    RansacOptions opt = Euclidean();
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
  StatusOr<RansacResult> r = RunRansac(P, Q, Eigen::VectorXd::Ones(n), Euclidean());
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->ok());
  EXPECT_EQ(r->outcome, RansacOutcome::kTooFewInliers);
  EXPECT_LT(r->num_inliers, Euclidean().min_inliers);
  EXPECT_TRUE(r->T.Matrix().isIdentity());
  for (uint8_t m : r->inlier_mask) EXPECT_EQ(m, 0);
  EXPECT_EQ(r->iterations, Euclidean().max_iterations);  // it tried hard before giving up
}

TEST(RansacTest, SeededAndReproducible) {
  const Problem p = MakeProblem(31, 120, 0.6, 0.1);
  RansacOptions opt = Euclidean();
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
  StatusOr<RansacResult> r = RunRansac(p.P, p.Q, p.w, Euclidean());
  ASSERT_TRUE(r.ok() && r->ok());
  EXPECT_EQ(r->num_candidates, 58);
  EXPECT_EQ(r->inlier_mask[3], 0);
  EXPECT_EQ(r->inlier_mask[10], 0);
  EXPECT_EQ(r->num_inliers, 58);
}

TEST(RansacTest, TooFewPointsAndDegenerateSamples) {
  const Problem small = MakeProblem(51, 5, 0.0, 0.01);
  StatusOr<RansacResult> r = RunRansac(small.P, small.Q, small.w, Euclidean());
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->outcome, RansacOutcome::kTooFewPoints);

  Eigen::Matrix3Xd line(3, 30);
  for (int i = 0; i < 30; ++i) line.col(i) = Eigen::Vector3d(0.5, -1, 2) * i;
  r = RunRansac(line, line, Eigen::VectorXd::Ones(30), Euclidean());
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->outcome, RansacOutcome::kDegenerate);
  EXPECT_FALSE(r->ok());
}

TEST(RansacTest, RejectsMalformedInputAndOptions) {
  const Problem p = MakeProblem(61, 20, 0.0, 0.01);
  EXPECT_EQ(RunRansac(p.P, p.Q.leftCols(19), p.w, Euclidean()).status().code(),
            StatusCode::kInvalidArgument);
  Eigen::Matrix3Xd bad = p.Q;
  bad(1, 4) = std::nan("");
  EXPECT_EQ(RunRansac(p.P, bad, p.w, Euclidean()).status().code(),
            StatusCode::kInvalidArgument);
  RansacOptions opt = Euclidean();
  opt.sample_size = 2;
  Status s = RunRansac(p.P, p.Q, p.w, opt).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("ransac.sample_size"), std::string::npos);
  opt = Euclidean();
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
    RansacOptions adaptive = Euclidean();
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

// A stereo scene as a camera sees it: points from 2 to 60 m, observed in both frames with
// Gaussian noise in pixels (u, v and disparity), so that far points carry metres of depth
// error; a small forward motion (0.6 m) like the rendered pairs'. Outliers are matched to a
// random pixel of the target image with a random valid disparity.
struct StereoProblem {
  SE3 T;
  Eigen::Matrix3Xd P, Q;
  std::vector<uint8_t> outlier;
};
StereoProblem MakeStereoProblem(const StereoCamera& cam, uint64_t seed, int n,
                                double outlier_fraction, double noise_px) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, noise_px);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  StereoProblem p;
  p.T = SE3(Eigen::AngleAxisd(0.02, Eigen::Vector3d::UnitY()).toRotationMatrix(),
            Eigen::Vector3d(0.05, 0.0, -0.6));
  p.P.resize(3, n);
  p.Q.resize(3, n);
  p.outlier.assign(static_cast<size_t>(n), 0);
  const double w = 2 * cam.calibration().cu, h = 2 * cam.calibration().cv;
  auto noisy = [&](const Eigen::Vector3d& x) {
    Eigen::Vector3d uvd = cam.Project(x);
    uvd += Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    uvd.z() = std::max(uvd.z(), cam.min_disparity());
    return cam.BackProject(uvd);
  };
  int i = 0;
  while (i < n) {
    const double z = 2.0 + 58.0 * uni(rng) * uni(rng);  // more near points than far
    const Eigen::Vector3d uvd(w * uni(rng), h * uni(rng), cam.calibration().fu *
                                                              cam.calibration().baseline / z);
    const Eigen::Vector3d ps = cam.BackProject(uvd);
    const Eigen::Vector3d pt = p.T * ps;
    const Eigen::Vector3d seen = cam.Project(pt);
    if (pt.z() < 1.0 || seen.x() < 0 || seen.x() > w || seen.y() < 0 || seen.y() > h) continue;
    p.P.col(i) = noisy(ps);
    if (i < static_cast<int>(outlier_fraction * n)) {
      p.outlier[static_cast<size_t>(i)] = 1;
      p.Q.col(i) = cam.BackProject(w * uni(rng), h * uni(rng), 2.0 + 30.0 * uni(rng));
    } else {
      p.Q.col(i) = noisy(pt);
    }
    ++i;
  }
  return p;
}

TEST(RansacReprojectionTest, ErrorIsThePixelDistanceOfTheStereoProjections) {
  // One inlier and one point displaced by a known (u, v, d) offset: the metric's verdict at
  // thresholds on either side of that offset's length, computed here with Project.
  const StereoCamera cam = *StereoCamera::Create(StereoCalibration{});
  const SE3 T(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.1, 0, -0.5));
  std::mt19937_64 rng(3);
  Eigen::Matrix3Xd P(3, 12), Q(3, 12);
  for (int i = 0; i < 12; ++i) {
    P.col(i) = Eigen::Vector3d(-4.0 + 0.7 * i, -1.0 + 0.2 * (i % 3), 6.0 + 2.5 * i);
    Q.col(i) = T * P.col(i);
  }
  const Eigen::Vector3d offset(1.2, -0.9, 0.8);  // pixels: |offset| = 1.70
  Q.col(7) = cam.BackProject(cam.Project(Q.col(7)) + offset);
  RansacOptions o;
  o.refit_rounds = 1;
  o.local_refinement = false;
  o.max_translation_sigma = 0;  // 12 points up to 33 m away: the metric alone is under test
  o.inlier_threshold_px = offset.norm() + 0.05;
  StatusOr<RansacResult> loose = RunRansac(P, Q, Eigen::VectorXd::Ones(12), o, &cam.calibration());
  ASSERT_TRUE(loose.ok() && loose->ok()) << loose.status();
  o.inlier_threshold_px = offset.norm() - 0.05;
  StatusOr<RansacResult> tight = RunRansac(P, Q, Eigen::VectorXd::Ones(12), o, &cam.calibration());
  ASSERT_TRUE(tight.ok() && tight->ok()) << tight.status();
  EXPECT_EQ(tight->inlier_mask[7], 0);
  EXPECT_EQ(tight->num_inliers, 11);
  EXPECT_LT(SE3::TranslationDistance(tight->T, T), 1e-9);  // refit on the 11 exact points
  // The loose refit leans toward point 7, which only shrinks its error: it stays in.
  EXPECT_EQ(loose->inlier_mask[7], 1);
  EXPECT_EQ(loose->num_inliers, 12);
}

TEST(RansacReprojectionTest, NeedsTheCameraAndValidatesIt) {
  const StereoCamera cam = *StereoCamera::Create(StereoCalibration{});
  const StereoProblem p = MakeStereoProblem(cam, 5, 40, 0.0, 0.3);
  const Eigen::VectorXd w = Eigen::VectorXd::Ones(40);
  Status s = RunRansac(p.P, p.Q, w, RansacOptions{}).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("calibration"), std::string::npos) << s;
  StereoCalibration bad;
  bad.baseline = std::nan("");
  EXPECT_EQ(RunRansac(p.P, p.Q, w, RansacOptions{}, &bad).status().code(),
            StatusCode::kInvalidArgument);
  RansacOptions o;
  o.inlier_metric = "mahalanobis";
  s = RunRansac(p.P, p.Q, w, o, &cam.calibration()).status();
  EXPECT_NE(s.message().find("ransac.inlier_metric"), std::string::npos) << s;
  o = RansacOptions{};
  o.inlier_threshold_px = 0;
  s = RunRansac(p.P, p.Q, w, o, &cam.calibration()).status();
  EXPECT_NE(s.message().find("ransac.inlier_threshold_px"), std::string::npos) << s;
}

// The case the public 4 m tolerance gets wrong: a 0.6 m motion with 40 % wrong matches.
// In pixels every true match is an inlier and no wrong one is; in metres a tolerance above
// the motion lets wrong matches in and one below it throws far true matches out.
TEST(RansacReprojectionTest, SeparatesWrongMatchesAtEveryDepthWhereMetresCannot) {
  const StereoCamera cam = *StereoCamera::Create(StereoCalibration{});
  double worst_px = 0, worst_m4 = 0;
  int px_wrong_labels = 0, m03_true_rejected = 0, m4_false_accepted = 0, truths = 0;
  for (uint64_t seed = 0; seed < 10; ++seed) {
    const StereoProblem p = MakeStereoProblem(cam, 300 + seed, 200, 0.4, 0.3);
    const Eigen::VectorXd w = Eigen::VectorXd::Ones(200);
    RansacOptions px;
    px.seed = static_cast<int64_t>(seed);
    StatusOr<RansacResult> a = RunRansac(p.P, p.Q, w, px, &cam.calibration());
    ASSERT_TRUE(a.ok() && a->ok()) << a.status();
    RansacOptions m4 = px;
    m4.inlier_metric = "euclidean";
    StatusOr<RansacResult> b = RunRansac(p.P, p.Q, w, m4);
    RansacOptions m03 = m4;
    m03.inlier_threshold = 0.3;
    StatusOr<RansacResult> c = RunRansac(p.P, p.Q, w, m03);
    ASSERT_TRUE(b.ok() && c.ok());
    for (size_t i = 0; i < p.outlier.size(); ++i) {
      const bool truth = !p.outlier[i];
      truths += truth;
      // 0.3 px noise in each of 6 coordinates: a true match is off by ~1 px, rarely 2.
      px_wrong_labels += (a->inlier_mask[i] == 1) != truth;
      if (b->ok()) m4_false_accepted += !truth && b->inlier_mask[i];
      if (c->ok()) m03_true_rejected += truth && !c->inlier_mask[i];
    }
    worst_px = std::max(worst_px, SE3::TranslationDistance(a->T, p.T));
    if (b->ok()) worst_m4 = std::max(worst_m4, SE3::TranslationDistance(b->T, p.T));
  }
  EXPECT_LT(px_wrong_labels, truths / 50);      // under 2 % of labels wrong
  EXPECT_GT(m4_false_accepted, 10);             // wrong matches pass 4 m
  EXPECT_GT(m03_true_rejected, truths / 5);     // far true matches fail 0.3 m
  EXPECT_LT(worst_px, 0.1);
  std::printf("worst translation error: reprojection %.3f m, euclidean 4 m %.3f m\n", worst_px,
              worst_m4);
}

// RANSAC asks whether its caller still wants the answer every 64 hypotheses and stops at
// the first "no": a million-iteration run whose caller gives up at the third question makes
// exactly three checks (running to the end would make 15625) and returns the caller's status.
TEST(RansacTest, StopsAtTheFirstCheckAfterItsCallerGaveUp) {
  const Problem p = MakeProblem(7, 200, 0.5, 0.05);
  RansacOptions opt = Euclidean();
  opt.iterations = opt.max_iterations = 1000000;
  opt.adaptive = false;
  opt.early_exit_ratio = 1.0;  // never reached: only cancellation ends the loop early
  int checks = 0;
  const Cancellation after_three(Cancellation::Clock::time_point::max(),
                                 [&checks] { return ++checks >= 3; }, "the caller gave up");
  CancellationScope scope(&after_three);
  const StatusOr<RansacResult> r = RunRansac(p.P, p.Q, p.w, opt);
  EXPECT_EQ(r.status().code(), StatusCode::kCancelled);
  EXPECT_EQ(r.status().message(), "ransac: abandoned, the caller gave up");
  EXPECT_EQ(checks, 3);
  // The same problem without a scope runs and localizes (a short run, for the time).
  CancellationScope none(nullptr);
  opt.iterations = opt.max_iterations = 200;
  const StatusOr<RansacResult> full = RunRansac(p.P, p.Q, p.w, opt);
  ASSERT_TRUE(full.ok()) << full.status();
  EXPECT_EQ(full->outcome, RansacOutcome::kSuccess);
  EXPECT_EQ(full->iterations, 200);
}

}  // namespace
}  // namespace noctua
