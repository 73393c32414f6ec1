#include "core/geometry/stereo_camera.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

namespace noctua {
namespace {

StereoCamera DefaultCamera() { return *StereoCamera::Create(StereoCalibration{}); }

TEST(StereoCameraTest, BackProjectInvertsProject) {
  const StereoCamera cam = DefaultCamera();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> ux(-10, 10), uz(0.5, 100);
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d p(ux(rng), ux(rng), uz(rng));
    const Eigen::Vector3d uvd = cam.Project(p);
    EXPECT_LT((cam.BackProject(uvd) - p).norm(), 1e-10 * p.norm());
  }
}

TEST(StereoCameraTest, MatchesPaperEquations) {
  // Anisotropic focal lengths exercise the fu/fv factor of the inverse model.
  StereoCalibration c;
  c.fu = 400;
  c.fv = 380;
  c.cu = 250;
  c.cv = 190;
  c.baseline = 0.25;
  const StereoCamera cam = *StereoCamera::Create(c);
  const double u = 300, v = 100, d = 20;
  const Eigen::Vector3d p = cam.BackProject(u, v, d);
  EXPECT_DOUBLE_EQ(p.x(), c.baseline * (u - c.cu) / d);
  EXPECT_DOUBLE_EQ(p.y(), c.baseline * (c.fu / c.fv) * (v - c.cv) / d);
  EXPECT_DOUBLE_EQ(p.z(), c.fu * c.baseline / d);
  // u = fu x / z + cu, v = fv y / z + cv, d = fu b / z.
  const Eigen::Vector3d uvd = cam.Project(p);
  EXPECT_NEAR(uvd.x(), u, 1e-12);
  EXPECT_NEAR(uvd.y(), v, 1e-12);
  EXPECT_NEAR(uvd.z(), d, 1e-12);
}

TEST(StereoCameraTest, FlagsOutOfRangeDisparities) {
  const StereoCamera cam = DefaultCamera();
  const double fb = 387.777 * 0.239965;
  EXPECT_NEAR(cam.min_disparity(), fb / 400.0, 1e-12);
  EXPECT_NEAR(cam.max_disparity(), fb / 0.1, 1e-9);
  EXPECT_TRUE(cam.IsValidDisparity(10.0));
  EXPECT_TRUE(cam.IsValidDisparity(cam.min_disparity()));
  EXPECT_FALSE(cam.IsValidDisparity(cam.min_disparity() * 0.999));  // beyond 400 m
  EXPECT_FALSE(cam.IsValidDisparity(cam.max_disparity() * 1.001));  // nearer than 0.1 m
  EXPECT_FALSE(cam.IsValidDisparity(0.0));
  EXPECT_FALSE(cam.IsValidDisparity(-3.0));
  EXPECT_FALSE(cam.IsValidDisparity(std::numeric_limits<double>::quiet_NaN()));
  EXPECT_FALSE(cam.IsValidDisparity(std::numeric_limits<double>::infinity()));
  EXPECT_TRUE(cam.IsValidDepth(0.1));
  EXPECT_FALSE(cam.IsValidDepth(400.5));
}

TEST(StereoCalibrationTest, RejectsNonsenseNamingTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    double StereoCalibration::*field;
    double value;
    const char* name;
  };
  const Case cases[] = {
      {&StereoCalibration::fu, nan, "calibration.fu"},
      {&StereoCalibration::fu, 0.0, "calibration.fu"},
      {&StereoCalibration::fv, -1.0, "calibration.fv"},
      {&StereoCalibration::cu, nan, "calibration.cu"},
      {&StereoCalibration::cv, -5.0, "calibration.cv"},
      {&StereoCalibration::baseline, 0.0, "calibration.baseline"},
      {&StereoCalibration::baseline, std::numeric_limits<double>::infinity(),
       "calibration.baseline"},
  };
  for (const Case& c : cases) {
    StereoCalibration calib;
    calib.*(c.field) = c.value;
    const Status s = calib.Validate();
    ASSERT_FALSE(s.ok()) << c.name;
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(s.message().rfind(c.name, 0), 0u) << s.message();
    EXPECT_FALSE(StereoCamera::Create(calib).ok());
  }
  EXPECT_TRUE(StereoCalibration{}.Validate().ok());
}

TEST(StereoCameraTest, RejectsBadDepthRange) {
  EXPECT_FALSE(StereoCamera::Create(StereoCalibration{}, 0.0, 10.0).ok());
  EXPECT_FALSE(StereoCamera::Create(StereoCalibration{}, 5.0, 5.0).ok());
  EXPECT_FALSE(StereoCamera::Create(StereoCalibration{}, 1.0, std::nan("")).ok());
}

TEST(StereoCalibrationTest, ScaledCalibrationProjectsConsistently) {
  // A point seen at pixel centre (u, v) at 512 x 384 appears at ((u + .5) s - .5) at 128 x 96.
  const StereoCamera full = DefaultCamera();
  const StereoCamera quarter = *StereoCamera::Create(StereoCalibration{}.Scaled(0.25, 0.25));
  const Eigen::Vector3d p(1.5, -0.7, 12.0);
  const Eigen::Vector3d a = full.Project(p), b = quarter.Project(p);
  EXPECT_NEAR(b.x(), (a.x() + 0.5) * 0.25 - 0.5, 1e-12);
  EXPECT_NEAR(b.y(), (a.y() + 0.5) * 0.25 - 0.5, 1e-12);
  EXPECT_NEAR(b.z(), a.z() * 0.25, 1e-12);  // disparity scales with the image width
}

}  // namespace
}  // namespace noctua
