#include "core/geometry/path_errors.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "tests/geometry/test_util.h"

namespace noctua {
namespace {

VehicleRelativePose Planar(double x, double y, double yaw) {
  return VehicleRelativePose(SE3(RotationFromRollPitchYaw(0, 0, yaw), Eigen::Vector3d(x, y, 0)));
}

TEST(PathErrorTest, PureOffsetAndPureYawComeOutExactly) {
  // Estimate = truth + an offset: xi = log(T_est^-1 T_gt) = log(translation(-offset)).
  PathError e = ComputePathError(Planar(0.3, -0.2, 0), Planar(0, 0, 0));
  EXPECT_DOUBLE_EQ(e.dx, -0.3);
  EXPECT_DOUBLE_EQ(e.dy, 0.2);
  EXPECT_DOUBLE_EQ(e.dtheta_deg, 0.0);

  e = ComputePathError(Planar(0, 0, 2.0 * M_PI / 180.0), Planar(0, 0, 0));
  EXPECT_NEAR(e.dtheta_deg, -2.0, 1e-12);
  EXPECT_NEAR(e.dx, 0.0, 1e-15);
  EXPECT_NEAR(e.dy, 0.0, 1e-15);
}

TEST(PathErrorTest, YawAndOffsetTogetherMatchTheSe2ClosedForm) {
  // For a planar error transform with yaw th and translation t, the SE(2) logarithm is
  // rho = V(th)^-1 t with V = [[s, -(1-c)], [(1-c), s]] / th (s = sin th, c = cos th).
  const double th = 5.0 * M_PI / 180.0;
  const Eigen::Vector2d t(0.4, -0.15);
  const VehicleRelativePose truth = Planar(1.0, 0.5, 0.2);
  const VehicleRelativePose err(SE3(RotationFromRollPitchYaw(0, 0, th), {t.x(), t.y(), 0}));
  // T_est^-1 T_gt = err  =>  T_est = T_gt err^-1.
  const VehicleRelativePose est(truth.se3() * err.se3().Inverse());
  Eigen::Matrix2d V;
  V << std::sin(th), -(1 - std::cos(th)), 1 - std::cos(th), std::sin(th);
  V /= th;
  const Eigen::Vector2d rho = V.inverse() * t;
  const PathError e = ComputePathError(est, truth);
  EXPECT_NEAR(e.dx, rho.x(), 1e-12);
  EXPECT_NEAR(e.dy, rho.y(), 1e-12);
  EXPECT_NEAR(e.dtheta_deg, 5.0, 1e-12);
}

TEST(PathErrorTest, VehicleFrameConversionUsesMounting) {
  // A camera-frame relative pose built from a vehicle-frame one must come back unchanged,
  // and a pure forward motion of the vehicle is a motion along the camera's optical axis
  // tilted down by the mounting's pitch (the In-the-Dark camera looks ~19 deg down).
  const CameraMounting mount = CameraMounting::InTheDark();
  const VehicleRelativePose v = Planar(0.7, -0.3, 0.05);
  const VehicleRelativePose back = mount.ToVehicle(mount.ToCamera(v));
  EXPECT_LT((back.se3().Matrix() - v.se3().Matrix()).cwiseAbs().maxCoeff(), 1e-12);

  const RelativePose cam = mount.ToCamera(Planar(-1.0, 0, 0));  // target is 1 m ahead
  // Points move towards the camera by 1 m along the vehicle's x axis, which in camera
  // coordinates is R_sv * e_x: mostly -z, with a y component from the down tilt.
  const Eigen::Vector3d ex_cam = mount.T_sv().rotation() * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(ex_cam.z(), 0.943815, 1e-5);
  EXPECT_LT((cam.se3().translation() + ex_cam).norm(), 1e-12);
}

TEST(PathErrorTest, SummaryRmsMeanSuccessAndFailures) {
  PathErrorAccumulator acc;
  acc.AddLocalized({0.1, -0.2, 1.0}, 100);
  acc.AddLocalized({-0.3, 0.0, -3.0}, 50);  // yaw error 3 deg: not a success
  acc.AddFailure(3);
  const PathErrorSummary s = acc.Summary();
  EXPECT_EQ(s.pairs, 3);
  EXPECT_EQ(s.localized, 2);
  EXPECT_EQ(s.failed, 1);
  EXPECT_NEAR(s.rms_dx, std::sqrt((0.01 + 0.09) / 2), 1e-15);
  EXPECT_NEAR(s.rms_dy, std::sqrt(0.04 / 2), 1e-15);
  EXPECT_NEAR(s.rms_dtheta_deg, std::sqrt((1.0 + 9.0) / 2), 1e-15);
  EXPECT_NEAR(s.mean_abs_dx, 0.2, 1e-15);
  EXPECT_NEAR(s.mean_abs_dtheta_deg, 2.0, 1e-15);
  EXPECT_NEAR(s.mean_inliers, 153.0 / 3, 1e-12);
  EXPECT_NEAR(s.success_rate, 1.0 / 3, 1e-15);

  PathErrorAccumulator other;
  other.AddLocalized({0.0, 0.0, 0.0}, 10);
  acc.Merge(other);
  EXPECT_EQ(acc.Summary().pairs, 4);
  EXPECT_NEAR(acc.Summary().success_rate, 0.5, 1e-15);
}

TEST(PathErrorTest, MediansOfAbsoluteErrorsAndNoErrorsWithoutALocalizedPair) {
  PathErrorAccumulator acc;
  acc.AddFailure(2);
  EXPECT_FALSE(acc.Summary().has_errors());
  acc.AddLocalized({0.5, -0.1, 4.0}, 10);
  acc.AddLocalized({-0.1, 0.3, -1.0}, 10);
  acc.AddLocalized({2.0, 0.0, 0.5}, 10);
  PathErrorSummary s = acc.Summary();
  EXPECT_TRUE(s.has_errors());
  EXPECT_DOUBLE_EQ(s.median_abs_dx, 0.5);  // of 0.1, 0.5, 2.0; the failure does not count
  EXPECT_DOUBLE_EQ(s.median_abs_dy, 0.1);
  EXPECT_DOUBLE_EQ(s.median_abs_dtheta_deg, 1.0);
  PathErrorAccumulator more;  // an even count: the mean of the middle two
  more.AddLocalized({-0.3, 0.2, 3.0}, 10);
  acc.Merge(more);
  s = acc.Summary();
  EXPECT_DOUBLE_EQ(s.median_abs_dx, 0.4);
  EXPECT_DOUBLE_EQ(s.median_abs_dy, 0.15);
  EXPECT_DOUBLE_EQ(s.median_abs_dtheta_deg, 2.0);
}

}  // namespace
}  // namespace noctua
