#include "core/features/surf_detector.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/surf/synthetic_scene.h"

namespace noctua {
namespace {

// The box filters' response to a Gaussian blob in the continuum (filters of any real size L,
// lobes L / 3 wide and 2 L / 3 tall, no gap), by erf: the box filters' scale of best response,
// reported as s = 1.2 L / 9, is a fixed fraction of the blob's sigma. It is not 1: the boxes
// smooth more than the sigma = 1.2 of their 9 x 9 nominal (their centre lobe is L / 3 wide).
double BoxMeanOfGaussian(double x0, double x1, double y0, double y1, double sigma) {
  const auto P = [sigma](double a, double b) {
    return 0.5 * (std::erf(b / (sigma * std::sqrt(2.0))) - std::erf(a / (sigma * std::sqrt(2.0))));
  };
  return P(x0, x1) * P(y0, y1) / ((x1 - x0) * (y1 - y0));
}
double ContinuumDet(double L, double sigma) {
  const double l = L / 3, h = l;  // half height of a Dxx lobe
  const double dxx = BoxMeanOfGaussian(-1.5 * l, -0.5 * l, -h, h, sigma) -
                     2 * BoxMeanOfGaussian(-0.5 * l, 0.5 * l, -h, h, sigma) +
                     BoxMeanOfGaussian(0.5 * l, 1.5 * l, -h, h, sigma);
  const double dxy =
      2 * BoxMeanOfGaussian(-l, 0, -l, 0, sigma) - 2 * BoxMeanOfGaussian(0, l, -l, 0, sigma);
  return dxx * dxx - 0.81 * dxy * dxy;
}
// s of the best response to a blob of sigma 1 (scale invariance makes it s / sigma).
double ContinuumScaleRatio() {
  double best_L = 0, best = -1;
  for (double L = 2.0; L < 20.0; L += 1e-3) {
    const double d = ContinuumDet(L, 1.0);
    if (d > best) {
      best = d;
      best_L = L;
    }
  }
  return 1.2 * best_L / 9.0;
}

std::vector<SurfKeypoint> Detect(const cv::Mat& image, const SurfOptions& options = {}) {
  StatusOr<IntegralImage> ii = IntegralImage::Create(image);
  EXPECT_TRUE(ii.ok());
  StatusOr<std::vector<SurfKeypoint>> kps = DetectSurfKeypoints(*ii, options);
  EXPECT_TRUE(kps.ok()) << kps.status();
  return kps.ok() ? *kps : std::vector<SurfKeypoint>{};
}

TEST(SurfDetectorTest, ContinuumModelRatio) {
  const double ratio = ContinuumScaleRatio();
  EXPECT_GT(ratio, 0.6);
  EXPECT_LT(ratio, 0.75);
}

TEST(SurfDetectorTest, FindsSingleBlobsAtTheirPlaceAndScale) {
  const double ratio = ContinuumScaleRatio();
  for (double sigma : {3.0, 4.0, 6.0, 8.0, 11.0}) {
    for (double amplitude : {-0.4, 0.4}) {
      const double x0 = 61.3, y0 = 47.7;
      const cv::Mat image = testing::RenderBlobs(128, 96, 0.5, {{x0, y0, sigma, amplitude}});
      const std::vector<SurfKeypoint> kps = Detect(image);
      ASSERT_FALSE(kps.empty()) << "sigma " << sigma;
      const SurfKeypoint& best = kps.front();
      EXPECT_NEAR(best.x, x0, 0.15) << "sigma " << sigma;
      EXPECT_NEAR(best.y, y0, 0.15) << "sigma " << sigma;
      EXPECT_NEAR(best.scale / (ratio * sigma), 1.0, 0.12) << "sigma " << sigma;
      EXPECT_EQ(best.laplacian, amplitude < 0 ? 1 : -1);  // dark blob: positive trace
      EXPECT_NEAR(best.scale, SurfScaleFromSize(best.size), 1e-12);
      // Nothing else: at most the same blob found again by the next octave.
      for (const SurfKeypoint& k : kps) {
        EXPECT_LT(std::hypot(k.x - x0, k.y - y0), 0.5) << "sigma " << sigma;
        EXPECT_NEAR(k.scale / best.scale, 1.0, 0.15);
      }
    }
  }
}

TEST(SurfDetectorTest, FindsSeveralBlobsInOneImage) {
  const double ratio = ContinuumScaleRatio();
  const std::vector<testing::Blob> blobs = {{24.5, 24.0, 3.5, -0.35},
                                            {90.2, 22.7, 5.0, 0.3},
                                            {30.0, 70.4, 4.2, 0.4},
                                            {95.6, 68.1, 3.0, -0.3},
                                            {62.0, 47.0, 2.8, 0.35}};
  const cv::Mat image = testing::RenderBlobs(128, 96, 0.5, blobs);
  const std::vector<SurfKeypoint> kps = Detect(image);
  for (const testing::Blob& b : blobs) {
    const SurfKeypoint* found = nullptr;
    for (const SurfKeypoint& k : kps) {
      if (std::hypot(k.x - b.x, k.y - b.y) < 0.5 && (!found || k.response > found->response)) {
        found = &k;
      }
    }
    ASSERT_NE(found, nullptr) << "blob at " << b.x << ", " << b.y;
    EXPECT_NEAR(found->scale / (ratio * b.sigma), 1.0, 0.12) << "blob at " << b.x << ", " << b.y;
    EXPECT_EQ(found->laplacian, b.amplitude < 0 ? 1 : -1);
  }
  // Every keypoint belongs to one of the blobs.
  for (const SurfKeypoint& k : kps) {
    double nearest = 1e9;
    for (const testing::Blob& b : blobs)
      nearest = std::min(nearest, std::hypot(k.x - b.x, k.y - b.y));
    EXPECT_LT(nearest, 1.0) << "stray keypoint at " << k.x << ", " << k.y;
  }
  // Strongest first.
  for (size_t i = 1; i < kps.size(); ++i) EXPECT_GE(kps[i - 1].response, kps[i].response);
}

TEST(SurfDetectorTest, ResponseScalesWithSquaredContrastAndIgnoresOffsets) {
  const cv::Mat strong = testing::RenderBlobs(64, 64, 0.5, {{31.0, 32.0, 4.0, 0.4}});
  const cv::Mat weak = testing::RenderBlobs(64, 64, 0.5, {{31.0, 32.0, 4.0, 0.1}});
  const cv::Mat shifted = testing::RenderBlobs(64, 64, 0.7, {{31.0, 32.0, 4.0, 0.1}});
  SurfOptions options;
  options.hessian_threshold = 1e-6;
  const std::vector<SurfKeypoint> a = Detect(strong, options);
  const std::vector<SurfKeypoint> b = Detect(weak, options);
  const std::vector<SurfKeypoint> c = Detect(shifted, options);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_NEAR(b[0].response / a[0].response, 1.0 / 16.0, 1e-5);  // det is quadratic in intensity
  EXPECT_NEAR(c[0].response, b[0].response, 1e-6 * b[0].response);
  EXPECT_NEAR(a[0].x, b[0].x, 1e-4);
  EXPECT_NEAR(a[0].size, b[0].size, 1e-3);
  // The threshold is on det(H) of [0, 1] images: a = 0.1 gives det ~ 0.1^2 x 0.12 / 0.16.
  SurfOptions defaults;
  EXPECT_NEAR(defaults.hessian_threshold, 100.0 / 65025.0, 1e-15);
  options.hessian_threshold = b[0].response * 1.01;
  EXPECT_TRUE(Detect(weak, options).empty());
  options.hessian_threshold = b[0].response * 0.5;
  EXPECT_EQ(Detect(weak, options).size(), 1u);
}

TEST(SurfDetectorTest, FlatImagesAndTinyImagesHaveNoKeypoints) {
  EXPECT_TRUE(Detect(cv::Mat(96, 128, CV_32FC1, cv::Scalar(0.3))).empty());
  EXPECT_TRUE(Detect(testing::RenderBlobs(20, 20, 0.5, {{10, 10, 3, 0.4}})).empty());
}

TEST(SurfDetectorTest, MaxKeypointsKeepsTheStrongest) {
  const std::vector<testing::Blob> blobs = {
      {24.5, 24.0, 3.5, -0.2}, {90.2, 22.7, 5.0, 0.3}, {30.0, 70.4, 4.2, 0.4}};
  const cv::Mat image = testing::RenderBlobs(128, 96, 0.5, blobs);
  SurfOptions options;
  const std::vector<SurfKeypoint> all = Detect(image, options);
  options.max_keypoints = 2;
  const std::vector<SurfKeypoint> two = Detect(image, options);
  ASSERT_GE(all.size(), 3u);
  ASSERT_EQ(two.size(), 2u);
  EXPECT_EQ(two[0].x, all[0].x);
  EXPECT_EQ(two[1].x, all[1].x);
  options.octaves = 0;
  StatusOr<IntegralImage> ii = IntegralImage::Create(image);
  ASSERT_TRUE(ii.ok());
  EXPECT_EQ(DetectSurfKeypoints(*ii, options).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace noctua
