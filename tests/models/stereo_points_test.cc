#include "core/models/stereo_points.h"

#include <cmath>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "tests/models/test_util.h"

namespace noctua {
namespace {

StereoCamera TestCamera() {
  StereoCalibration c;
  c.fu = 100;
  c.fv = 90;
  c.cu = 31.5;
  c.cv = 23.5;
  c.baseline = 0.24;
  return *StereoCamera::Create(c);  // disparity range [0.06, 240]
}

TEST(StereoPointsTest, MatchesTheEigenCameraWithNearestDisparity) {
  const StereoCamera cam = TestCamera();
  at::Tensor disp = testing::Rand({2, 48, 64}, 1, 1.0, 20.0, at::kDouble);
  at::Tensor pts = at::stack({testing::Rand({2, 30}, 2, 0, 63, at::kDouble),
                              testing::Rand({2, 30}, 3, 0, 47, at::kDouble)}, -1);
  StatusOr<StereoPoints> sp = BackProjectKeypoints(pts, disp, cam);
  ASSERT_TRUE(sp.ok()) << sp.status();
  ASSERT_TRUE(sp->points.sizes().equals({2, 30, 3}));
  EXPECT_TRUE(sp->valid.all().item<bool>());
  auto p = pts.accessor<double, 3>();
  auto d = disp.accessor<double, 3>();
  auto q = sp->points.accessor<double, 3>();
  for (int b = 0; b < 2; ++b) {
    for (int i = 0; i < 30; ++i) {
      const double u = p[b][i][0], v = p[b][i][1];
      const double di = d[b][static_cast<int>(std::lround(v))][static_cast<int>(std::lround(u))];
      const Eigen::Vector3d e = cam.BackProject(u, v, di);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(q[b][i][k], e(k), 1e-9);
    }
  }
  // (B, 1, H, W) disparity gives the same points.
  StatusOr<StereoPoints> sp4 = BackProjectKeypoints(pts, disp.unsqueeze(1), cam);
  ASSERT_TRUE(sp4.ok());
  EXPECT_TRUE(sp4->points.equal(sp->points));
  // Projecting back gives the keypoints.
  EXPECT_LE(testing::MaxAbsDiff(ProjectPoints(sp->points, cam.calibration()), pts), 1e-9);
}

TEST(StereoPointsTest, InvalidDisparityIsMarkedAndStaysFinite) {
  const StereoCamera cam = TestCamera();
  at::Tensor disp = at::full({1, 16, 16}, 5.0, at::TensorOptions().dtype(at::kFloat));
  disp[0][2][3] = 1e-4;  // depth 240 km: too far
  disp[0][4][5] = 1000;  // too close
  disp[0][6][7] = std::nan("");
  at::Tensor pts = at::tensor({3.2f, 1.8f, 5.0f, 4.4f, 7.4f, 6.3f, 10.0f, 10.0f}).view({1, 4, 2});
  StatusOr<StereoPoints> sp = BackProjectKeypoints(pts, disp, cam);
  ASSERT_TRUE(sp.ok());
  EXPECT_FALSE(sp->valid[0][0].item<bool>());
  EXPECT_FALSE(sp->valid[0][1].item<bool>());
  EXPECT_FALSE(sp->valid[0][2].item<bool>());
  EXPECT_TRUE(sp->valid[0][3].item<bool>());
  EXPECT_TRUE(testing::AllFinite(sp->points));
  EXPECT_NEAR(sp->points[0][3][2].item<double>(), 100 * 0.24 / 5.0, 1e-5);
}

TEST(StereoPointsTest, GradientInPixelsIsBaselineOverDisparity) {
  const StereoCamera cam = TestCamera();
  at::Tensor disp = at::full({1, 8, 8}, 4.0, at::TensorOptions().dtype(at::kDouble));
  at::Tensor pts = at::tensor({2.3, 4.6}, at::kDouble).view({1, 1, 2}).set_requires_grad(true);
  StatusOr<StereoPoints> sp = BackProjectKeypoints(pts, disp, cam);
  ASSERT_TRUE(sp.ok());
  (sp->points.select(-1, 0) + sp->points.select(-1, 1) * 10).sum().backward();
  EXPECT_NEAR(pts.grad()[0][0][0].item<double>(), 0.24 / 4.0, 1e-12);
  EXPECT_NEAR(pts.grad()[0][0][1].item<double>(), 10 * 0.24 / 4.0 * (100.0 / 90.0), 1e-12);
}

TEST(StereoPointsTest, TransformsRoundTripThroughTensors) {
  const SE3 T = SE3::Exp((Vector6d() << 0.3, -1.2, 2.0, 0.1, -0.2, 0.3).finished());
  at::Tensor M = Se3ToTensor(T, at::TensorOptions().dtype(at::kDouble));
  const SE3 back = TensorToSe3(M);
  EXPECT_LT(SE3::RotationAngle(T, back), 1e-12);
  EXPECT_LT(SE3::TranslationDistance(T, back), 1e-12);
  at::Tensor p = testing::Randn({2, 5, 3}, 4, at::kDouble);
  at::Tensor q = TransformPoints(M.unsqueeze(0).repeat({2, 1, 1}), p);
  at::Tensor q1 = TransformPoints(M, p);
  EXPECT_LE(testing::MaxAbsDiff(q, q1), 1e-12);
  const Eigen::Vector3d e = T * Eigen::Vector3d(p[1][2][0].item<double>(),
                                                p[1][2][1].item<double>(),
                                                p[1][2][2].item<double>());
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(q[1][2][k].item<double>(), e(k), 1e-12);
}

}  // namespace
}  // namespace noctua
