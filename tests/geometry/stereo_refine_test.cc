#include "core/geometry/stereo_refine.h"

#include <cmath>
#include <algorithm>
#include <random>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "core/geometry/svd_pose.h"

namespace noctua {
namespace {

// Points seen by a stereo camera (In-the-Dark calibration at 512 x 384) from 3 to 60 m,
// before and after a 0.8 m forward motion with a small turn, observed with Gaussian pixel
// noise in (u, v, d) in both frames.
struct Scene {
  StereoCamera camera = *StereoCamera::Create(StereoCalibration{});
  SE3 T = SE3(Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitY()).toRotationMatrix(),
              Eigen::Vector3d(0.1, 0.02, -0.8));
  Eigen::Matrix3Xd P, Q;
  Eigen::VectorXd w;
  std::vector<int> all;
};

// Three draws in a fixed order (a function's arguments are evaluated in an unspecified order:
// GCC and clang draw Eigen::Vector3d(unit(rng), unit(rng), unit(rng)) differently).
Eigen::Vector3d Normal3(std::normal_distribution<double>& unit, std::mt19937_64& rng) {
  const double x = unit(rng), y = unit(rng), z = unit(rng);
  return Eigen::Vector3d(x, y, z);
}

// noise_px in the target's observations; source_noise_px in the source's.
Scene MakeScene(uint64_t seed, int n, double noise_px, double source_noise_px = -1) {
  if (source_noise_px < 0) source_noise_px = noise_px;
  Scene s;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> unit(0.0, 1.0);
  s.P.resize(3, n);
  s.Q.resize(3, n);
  s.w = Eigen::VectorXd::Ones(n);
  const StereoCalibration& c = s.camera.calibration();
  auto observe = [&](const Eigen::Vector3d& x, double sigma) {
    Eigen::Vector3d uvd = s.camera.Project(x) + sigma * Normal3(unit, rng);
    uvd.z() = std::max(uvd.z(), 0.2);
    return s.camera.BackProject(uvd);
  };
  for (int i = 0; i < n; ++i) {
    const double z = 3.0 + 57.0 * uni(rng) * uni(rng);
    const double u = 512 * uni(rng), v = 384 * uni(rng);
    const Eigen::Vector3d p = s.camera.BackProject(u, v, c.fu * c.baseline / z);
    s.P.col(i) = observe(p, source_noise_px);
    s.Q.col(i) = observe(s.T * p, noise_px);
    s.all.push_back(i);
  }
  return s;
}

double Cost(const Scene& s, const SE3& T) {
  double cost = 0;
  for (int i : s.all) {
    const Eigen::Vector3d a = s.camera.Project(T * Eigen::Vector3d(s.P.col(i)));
    const Eigen::Vector3d b = s.camera.Project(s.Q.col(i));
    cost += s.w(i) * (a - b).squaredNorm();
  }
  return cost;
}

TEST(StereoRefineTest, ExactDataFromAPerturbedStartGivesTheTruePose) {
  Scene s = MakeScene(1, 60, 0.0);
  const SE3 start = SE3::Exp((Vector6d() << 0.2, -0.1, 0.3, 0.02, -0.01, 0.03).finished()) * s.T;
  StatusOr<StereoRefinement> r =
      RefinePoseStereo(s.P, s.Q, s.w, s.all, s.camera.calibration(), start, 20);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LT(SE3::TranslationDistance(r->T, s.T), 1e-8);
  EXPECT_LT(SE3::RotationAngle(r->T, s.T), 1e-9);
  EXPECT_LT(r->rms_px, 1e-6);
}

// At the refined pose the reprojection cost (computed here with StereoCamera::Project) is
// at a minimum: no small step along any of the 6 directions lowers it, and it is below the
// cost of the weighted SVD pose the refinement starts from.
TEST(StereoRefineTest, RefinedPoseMinimisesTheReprojectionCost) {
  Scene s = MakeScene(2, 80, 0.5);
  s.w = Eigen::VectorXd::LinSpaced(80, 0.2, 1.0);
  StatusOr<SE3> svd = WeightedSvdPose(s.P, s.Q, s.w);
  ASSERT_TRUE(svd.ok());
  StatusOr<StereoRefinement> r =
      RefinePoseStereo(s.P, s.Q, s.w, s.all, s.camera.calibration(), *svd, 20);
  ASSERT_TRUE(r.ok()) << r.status();
  const double c0 = Cost(s, r->T);
  EXPECT_LT(c0, Cost(s, *svd));
  EXPECT_NEAR(r->rms_px, std::sqrt(c0 / s.w.sum()), 1e-9);
  for (int k = 0; k < 6; ++k) {
    for (double h : {-1e-4, 1e-4}) {
      Vector6d d = Vector6d::Zero();
      d(k) = h;
      EXPECT_GE(Cost(s, SE3::Exp(d) * r->T), c0 - 1e-9) << "direction " << k << " step " << h;
    }
  }
}

// Far points carry metres of depth noise: the 3D least squares pose suffers from it, the
// reprojection pose much less (200 scenes, noise in both frames).
TEST(StereoRefineTest, BeatsTheSvdOnFarNoisyPoints) {
  std::vector<double> err_svd, err_ml;
  for (uint64_t seed = 0; seed < 200; ++seed) {
    Scene s = MakeScene(100 + seed, 60, 0.5);
    StatusOr<SE3> svd = WeightedSvdPose(s.P, s.Q, s.w);
    ASSERT_TRUE(svd.ok());
    StatusOr<StereoRefinement> r =
        RefinePoseStereo(s.P, s.Q, s.w, s.all, s.camera.calibration(), *svd, 20);
    ASSERT_TRUE(r.ok()) << r.status();
    err_svd.push_back(SE3::TranslationDistance(*svd, s.T));
    err_ml.push_back(SE3::TranslationDistance(r->T, s.T));
  }
  std::sort(err_svd.begin(), err_svd.end());
  std::sort(err_ml.begin(), err_ml.end());
  std::printf("median translation error: svd %.3f m, reprojection %.4f m\n", err_svd[100],
              err_ml[100]);
  EXPECT_LT(err_ml[100], 0.2 * err_svd[100]);
}

// The predicted translation sigma against the spread of the estimates over noise draws
// (Monte Carlo, 300 draws of the same scene). With noise in the target's observations only,
// the model the covariance assumes, they agree; with the source's noise too (errors in the
// variables, not modelled) the prediction is low, by a factor measured here at about 1.6.
TEST(StereoRefineTest, PredictsTheSpreadOfItsOwnEstimates) {
  for (double source_noise : {0.0, 0.5}) {
    std::vector<Eigen::Vector3d> ts;
    double sigma = 0;
    for (uint64_t draw = 0; draw < 300; ++draw) {
      // Same points (geometry seed 7), fresh noise: the seed differs only in the noise draws.
      Scene geometry = MakeScene(7, 60, 0.0);
      Scene s = MakeScene(7, 60, 0.0);
      std::mt19937_64 rng(1000 + draw);
      std::normal_distribution<double> unit(0.0, 1.0);
      for (int i = 0; i < 60; ++i) {
        Eigen::Vector3d q = s.camera.Project(geometry.Q.col(i));
        q += 0.5 * Normal3(unit, rng);
        s.Q.col(i) = s.camera.BackProject(q);
        Eigen::Vector3d p = s.camera.Project(geometry.P.col(i));
        p += source_noise * Normal3(unit, rng);
        s.P.col(i) = s.camera.BackProject(p);
      }
      StatusOr<StereoRefinement> r =
          RefinePoseStereo(s.P, s.Q, s.w, s.all, s.camera.calibration(), s.T, 20);
      ASSERT_TRUE(r.ok()) << r.status();
      ts.push_back(r->T.translation() - s.T.translation());
      sigma += r->translation_sigma / 300.0;
    }
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& t : ts) mean += t / 300.0;
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3d& t : ts) cov += (t - mean) * (t - mean).transpose() / 299.0;
    const double observed = std::sqrt(cov.selfadjointView<Eigen::Lower>().eigenvalues().maxCoeff());
    std::printf("source noise %.1f px: sigma predicted %.4f m, observed %.4f m\n", source_noise,
                sigma, observed);
    if (source_noise == 0) {
      EXPECT_NEAR(sigma, observed, 0.2 * observed);
    } else {
      EXPECT_GT(sigma, 0.4 * observed);
      EXPECT_LT(sigma, 1.1 * observed);
    }
  }
}

TEST(StereoRefineTest, LeavesOutSourcePointsBehindTheCameraAtTheInitialPose) {
  Scene s = MakeScene(11, 30, 0.0);
  // Two wrong matches whose source points the true pose puts behind the camera.
  s.P.col(4) = Eigen::Vector3d(0.5, 0.1, -6.0);
  s.P.col(9) = Eigen::Vector3d(-1.0, 0.3, -20.0);
  StatusOr<StereoRefinement> r =
      RefinePoseStereo(s.P, s.Q, s.w, s.all, s.camera.calibration(), s.T, 20);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->used, 28);
  // Noise-free otherwise: the 28 remaining correspondences hold the true pose exactly.
  EXPECT_LT((r->T.translation() - s.T.translation()).norm(), 1e-6);
  EXPECT_LT(r->rms_px, 1e-6);
  // All but two behind: too few remain.
  for (int i = 2; i < 30; ++i) s.P.col(i) = Eigen::Vector3d(0, 0, -5.0 - i);
  EXPECT_EQ(RefinePoseStereo(s.P, s.Q, s.w, s.all, s.camera.calibration(), s.T, 20)
                .status().code(),
            StatusCode::kFailedPrecondition);
}

TEST(StereoRefineTest, RefusesTooFewAndDegenerateSets) {
  Scene s = MakeScene(3, 10, 0.0);
  const StereoCalibration& c = s.camera.calibration();
  EXPECT_EQ(RefinePoseStereo(s.P, s.Q, s.w, {0, 1}, c, s.T).status().code(),
            StatusCode::kFailedPrecondition);
  // Three copies of one point: rotation about it and depth along it are free.
  Eigen::Matrix3Xd P(3, 3), Q(3, 3);
  for (int i = 0; i < 3; ++i) {
    P.col(i) = s.P.col(0);
    Q.col(i) = s.Q.col(0);
  }
  EXPECT_EQ(RefinePoseStereo(P, Q, Eigen::VectorXd::Ones(3), {0, 1, 2}, c, s.T).status().code(),
            StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace noctua
