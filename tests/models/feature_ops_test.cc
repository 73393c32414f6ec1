#include "core/models/feature_ops.h"

#include <cmath>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "tests/models/test_util.h"

namespace noctua {
namespace {

// Bilinear interpolation between pixel centres, by hand.
double HandBilinear(const at::Tensor& img, int64_t b, int64_t c, double u, double v) {
  auto a = img.accessor<double, 4>();
  const int64_t H = img.size(2), W = img.size(3);
  const int64_t u0 = std::min<int64_t>(static_cast<int64_t>(std::floor(u)), W - 2);
  const int64_t v0 = std::min<int64_t>(static_cast<int64_t>(std::floor(v)), H - 2);
  const double fu = u - u0, fv = v - v0;
  return (1 - fu) * (1 - fv) * a[b][c][v0][u0] + fu * (1 - fv) * a[b][c][v0][u0 + 1] +
         (1 - fu) * fv * a[b][c][v0 + 1][u0] + fu * fv * a[b][c][v0 + 1][u0 + 1];
}

TEST(FeatureOpsTest, CellSoftmaxKeypointsMatchAnExplicitLoop) {
  at::Tensor det = testing::Randn({2, 1, 32, 48}, 1, at::kDouble) * 3;
  at::Tensor kp = CellSoftmaxKeypoints(det, 16);
  ASSERT_TRUE(kp.sizes().equals({2, 6, 2}));
  auto d = det.accessor<double, 4>();
  auto k = kp.accessor<double, 3>();
  for (int b = 0; b < 2; ++b) {
    for (int cy = 0; cy < 2; ++cy) {
      for (int cx = 0; cx < 3; ++cx) {
        double z = 0, su = 0, sv = 0, mx = -1e300;
        for (int y = 0; y < 16; ++y)
          for (int x = 0; x < 16; ++x) mx = std::max(mx, d[b][0][cy * 16 + y][cx * 16 + x]);
        for (int y = 0; y < 16; ++y)
          for (int x = 0; x < 16; ++x) {
            const double e = std::exp(d[b][0][cy * 16 + y][cx * 16 + x] - mx);
            z += e;
            su += e * (cx * 16 + x);
            sv += e * (cy * 16 + y);
          }
        const int n = cy * 3 + cx;
        EXPECT_NEAR(k[b][n][0], su / z, 1e-9);
        EXPECT_NEAR(k[b][n][1], sv / z, 1e-9);
      }
    }
  }
}

TEST(FeatureOpsTest, APeakedCellGivesItsPixel) {
  at::Tensor det = at::zeros({1, 1, 16, 32});
  det[0][0][5][7] = 100;   // cell 0: (u, v) = (7, 5)
  det[0][0][15][16] = 100;  // cell 1: (16, 15)
  at::Tensor kp = CellSoftmaxKeypoints(det);
  EXPECT_NEAR(kp[0][0][0].item<double>(), 7, 1e-4);
  EXPECT_NEAR(kp[0][0][1].item<double>(), 5, 1e-4);
  EXPECT_NEAR(kp[0][1][0].item<double>(), 16, 1e-4);
  EXPECT_NEAR(kp[0][1][1].item<double>(), 15, 1e-4);
}

TEST(FeatureOpsTest, BilinearSamplingMatchesHandInterpolation) {
  at::Tensor img = testing::Randn({2, 3, 7, 9}, 2, at::kDouble);
  at::Tensor pts = at::stack({testing::Rand({2, 10}, 3, 0, 8, at::kDouble),
                              testing::Rand({2, 10}, 4, 0, 6, at::kDouble)}, -1);
  pts[0][0][0] = 8.0;  // exactly on the last column and row
  pts[0][0][1] = 6.0;
  pts[1][1][0] = 3.0;  // exactly on a pixel centre
  pts[1][1][1] = 2.0;
  at::Tensor s = SampleBilinear(img, pts);
  ASSERT_TRUE(s.sizes().equals({2, 10, 3}));
  auto p = pts.accessor<double, 3>();
  for (int b = 0; b < 2; ++b)
    for (int n = 0; n < 10; ++n)
      for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(s[b][n][c].item<double>(), HandBilinear(img, b, c, p[b][n][0], p[b][n][1]),
                    1e-10);
  EXPECT_NEAR(s[1][1][2].item<double>(), img[1][2][2][3].item<double>(), 1e-12);
}

TEST(FeatureOpsTest, NearestSamplingRoundsAndClamps) {
  at::Tensor img = at::arange(12, at::TensorOptions().dtype(at::kFloat)).view({1, 1, 3, 4});
  at::Tensor pts = at::tensor({1.4f, 0.6f, 2.6f, 1.2f, -3.0f, 9.0f}).view({1, 3, 2});
  at::Tensor s = SampleNearest(img, pts);
  ASSERT_TRUE(s.sizes().equals({1, 3, 1}));
  EXPECT_EQ(s[0][0][0].item<float>(), 5.0f);   // (u, v) = (1, 1)
  EXPECT_EQ(s[0][1][0].item<float>(), 7.0f);   // (3, 1)
  EXPECT_EQ(s[0][2][0].item<float>(), 8.0f);   // clamped to (0, 2)
}

TEST(FeatureOpsTest, NormalisedDotOverLengthIsZncc) {
  at::Tensor a = testing::Randn({4, 50}, 5, at::kDouble) * 3 + 1;
  at::Tensor b = testing::Randn({4, 50}, 6, at::kDouble) + a * 0.5;
  at::Tensor z = ZnccNormalised(NormaliseDescriptors(a, -1), NormaliseDescriptors(b, -1));
  for (int i = 0; i < 4; ++i) {
    at::Tensor x = a[i] - a[i].mean(), y = b[i] - b[i].mean();
    const double expect = (x * y).sum().item<double>() /
                          std::sqrt((x * x).sum().item<double>() * (y * y).sum().item<double>());
    EXPECT_NEAR(z[i].item<double>(), expect, 1e-9);
  }
  at::Tensor n = NormaliseDescriptors(a, -1);
  EXPECT_LE(n.mean(-1).abs().max().item<double>(), 1e-12);
  EXPECT_LE((n.pow(2).mean(-1) - 1).abs().max().item<double>(), 1e-9);
}

TEST(FeatureOpsTest, PixelCoordinatesAreRowMajor) {
  at::Tensor c = PixelCoordinates(3, 5, at::TensorOptions().dtype(at::kFloat));
  ASSERT_TRUE(c.sizes().equals({15, 2}));
  EXPECT_EQ(c[7][0].item<float>(), 2.0f);
  EXPECT_EQ(c[7][1].item<float>(), 1.0f);
  EXPECT_EQ(c[14][0].item<float>(), 4.0f);
  EXPECT_EQ(c[14][1].item<float>(), 2.0f);
}

}  // namespace
}  // namespace noctua
