#include "core/features/surf_descriptor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>
#include <random>

#include "core/features/surf.h"
#include "tests/surf/synthetic_scene.h"

namespace noctua {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Many blobs of many sizes on a mid-grey background: plenty of keypoints, values in (0, 1).
cv::Mat BlobTexture(int width, int height, uint32_t seed, double contrast = 0.25) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, width), uy(0, height), us(1.5, 6.0);
  std::uniform_real_distribution<double> ua(-contrast, contrast);
  std::vector<testing::Blob> blobs;
  for (int i = 0; i < width * height / 60; ++i)
    blobs.push_back({ux(rng), uy(rng), us(rng), ua(rng)});
  cv::Mat image = testing::RenderBlobs(width, height, 0.5, blobs);
  cv::min(cv::max(image, 0.02), 0.98, image);
  return image;
}

IntegralImage Integral(const cv::Mat& image) {
  StatusOr<IntegralImage> ii = IntegralImage::Create(image);
  EXPECT_TRUE(ii.ok());
  return *ii;
}

double Distance(const cv::Mat& a, int i, const cv::Mat& b, int j) {
  return cv::norm(a.row(i), b.row(j), cv::NORM_L2);
}

TEST(SurfDescriptorTest, HaarResponsesOfARampAreItsSlopeTimesHalfTheSide) {
  // I = 0.3 + 0.01 x - 0.004 y sampled on pixels: mean(right) - mean(left) = 0.01 side / 2, and
  // likewise for y, at any real position when the half side is a whole number of pixels (the
  // average of the pixel staircase over a whole number of pixels is that of the ramp).
  cv::Mat ramp(40, 50, CV_32FC1);
  for (int y = 0; y < ramp.rows; ++y) {
    for (int x = 0; x < ramp.cols; ++x) ramp.at<float>(y, x) = 0.3f + 0.01f * x - 0.004f * y;
  }
  const IntegralImage ii = Integral(ramp);
  for (double side : {2.0, 4.0, 10.0}) {
    const HaarResponse h = ComputeHaarResponse(ii, 21.37, 17.8, side);
    EXPECT_NEAR(h.dx, 0.01 * side / 2, 1e-6) << side;
    EXPECT_NEAR(h.dy, -0.004 * side / 2, 1e-6) << side;
  }
  // Outside the image the border is replicated. A wavelet of side 4 centred on the left edge
  // (x = -0.5): its left half sees column 0 only (mean x = 0), its right half columns 0 and 1
  // (mean x = 0.5).
  const HaarResponse edge = ComputeHaarResponse(ii, -0.5, 20.0, 4.0);
  EXPECT_NEAR(edge.dx, 0.01 * 0.5, 1e-6);
}

TEST(SurfDescriptorTest, OrientationOfARampIsItsGradientDirection) {
  for (double alpha : {0.0, 0.3, 2.0, -1.2, 3.0}) {
    cv::Mat ramp(64, 64, CV_32FC1);
    for (int y = 0; y < ramp.rows; ++y) {
      for (int x = 0; x < ramp.cols; ++x) {
        ramp.at<float>(y, x) = static_cast<float>(
            0.5 + 0.004 * ((x - 32) * std::cos(alpha) + (y - 32) * std::sin(alpha)));
      }
    }
    const double angle = ComputeSurfOrientation(Integral(ramp), 32.0, 32.0, 2.0);
    EXPECT_NEAR(std::remainder(angle - alpha, 2 * kPi), 0.0, 1e-4) << alpha;
  }
  EXPECT_EQ(ComputeSurfOrientation(Integral(cv::Mat(32, 32, CV_32FC1, cv::Scalar(0.4))), 16, 16, 2),
            0.0);
}

TEST(SurfDescriptorTest, StepEdgeDescriptorHasTheExpectedStructure) {
  // A vertical step (dark left, bright right) through an upright keypoint: only the dx entries
  // of the two middle columns of sub-regions respond, positively, and |dx| = dx there.
  cv::Mat step(64, 64, CV_32FC1, cv::Scalar(0.2));
  step.colRange(32, 64).setTo(0.8);
  float d[kSurfDescriptorSize];
  ComputeSurfDescriptor(Integral(step), 31.5, 31.5, 1.6, 0.0, d);
  double norm = 0;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      const float* sub = d + 4 * (4 * i + j);
      EXPECT_NEAR(sub[1], 0.0f, 1e-6);  // no vertical change
      EXPECT_NEAR(sub[3], 0.0f, 1e-6);
      EXPECT_NEAR(sub[0], sub[2], 1e-6);
      if (j == 1 || j == 2) {
        EXPECT_GT(sub[0], 0.05f);
      } else {
        EXPECT_NEAR(sub[0], 0.0f, 1e-6);
      }
      for (int k = 0; k < 4; ++k) norm += sub[k] * sub[k];
    }
  }
  EXPECT_NEAR(norm, 1.0, 1e-5);
  // Rotating the keypoint by 180 degrees flips the sign of the sums and reverses the layout.
  float r[kSurfDescriptorSize];
  ComputeSurfDescriptor(Integral(step), 31.5, 31.5, 1.6, kPi, r);
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      EXPECT_NEAR(r[4 * (4 * i + j)], -d[4 * (4 * (3 - i) + (3 - j))], 1e-5);
      EXPECT_NEAR(r[4 * (4 * i + j) + 2], d[4 * (4 * (3 - i) + (3 - j)) + 2], 1e-5);
    }
  }
}

TEST(SurfDescriptorTest, InvariantToBrightnessOffsetAndContrastScaling) {
  const cv::Mat image = BlobTexture(128, 96, 21, 0.2);
  SurfOptions options;
  options.hessian_threshold = 1e-4;  // also keeps the weak ones after scaling the contrast
  StatusOr<SurfFeatures> base = DetectAndDescribeSurf(image, options);
  ASSERT_TRUE(base.ok());
  ASSERT_GT(base->keypoints.size(), 30u);
  // Brightness offset: same keypoints, same orientations, same descriptors.
  {
    const cv::Mat brighter = image + 0.15;
    StatusOr<SurfFeatures> f = DetectAndDescribeSurf(brighter, options);
    ASSERT_TRUE(f.ok());
    ASSERT_EQ(f->keypoints.size(), base->keypoints.size());
    for (size_t i = 0; i < f->keypoints.size(); ++i) {
      EXPECT_NEAR(f->keypoints[i].x, base->keypoints[i].x, 1e-3);
      EXPECT_NEAR(f->keypoints[i].y, base->keypoints[i].y, 1e-3);
      EXPECT_NEAR(f->keypoints[i].scale, base->keypoints[i].scale, 1e-3);
      EXPECT_NEAR(std::remainder(f->keypoints[i].angle - base->keypoints[i].angle, 2 * kPi), 0,
                  1e-3);
      EXPECT_LT(
          Distance(f->descriptors, static_cast<int>(i), base->descriptors, static_cast<int>(i)),
          1e-4);
    }
  }
  // Contrast scaling with an offset, I' = 0.6 I + 0.3: descriptors at the same keypoints are
  // unchanged (they are normalised), and the detector finds the same points (responses x 0.36).
  {
    const cv::Mat scaled = image * 0.6 + 0.3;
    const IntegralImage ii = Integral(scaled);
    std::vector<SurfKeypoint> kps = base->keypoints;
    AssignSurfOrientations(ii, false, &kps);
    const cv::Mat d = ComputeSurfDescriptors(ii, kps);
    for (size_t i = 0; i < kps.size(); ++i) {
      EXPECT_NEAR(std::remainder(kps[i].angle - base->keypoints[i].angle, 2 * kPi), 0, 1e-3);
      EXPECT_LT(Distance(d, static_cast<int>(i), base->descriptors, static_cast<int>(i)), 1e-4);
    }
    StatusOr<std::vector<SurfKeypoint>> found = DetectSurfKeypoints(ii, options);
    ASSERT_TRUE(found.ok());
    int same = 0;
    for (const SurfKeypoint& k : base->keypoints) {
      for (const SurfKeypoint& q : *found) {
        if (std::hypot(k.x - q.x, k.y - q.y) < 1e-3 &&
            std::abs(q.response - 0.36 * k.response) < 1e-4 * k.response) {
          ++same;
          break;
        }
      }
    }
    EXPECT_GE(same, static_cast<int>(base->keypoints.size()) * 9 / 10);
  }
  // Roughly, through 8-bit quantisation: I8' = round(0.7 I8 + 40) against I8.
  {
    cv::Mat i8, j8;
    image.convertTo(i8, CV_8U, 255.0);
    i8.convertTo(j8, CV_8U, 0.7, 40.0);
    StatusOr<cv::Mat> a = ToGreyFloat(i8);
    StatusOr<cv::Mat> b = ToGreyFloat(j8);
    ASSERT_TRUE(a.ok() && b.ok());
    StatusOr<SurfFeatures> fa = DetectAndDescribeSurf(*a, options);
    ASSERT_TRUE(fa.ok());
    const IntegralImage ib = Integral(*b);
    std::vector<SurfKeypoint> kps = fa->keypoints;
    AssignSurfOrientations(ib, false, &kps);
    const cv::Mat db = ComputeSurfDescriptors(ib, kps);
    double worst = 0, mean = 0;
    for (int i = 0; i < db.rows; ++i) {
      const double dist = Distance(db, i, fa->descriptors, i);
      worst = std::max(worst, dist);
      mean += dist / db.rows;
    }
    EXPECT_LT(mean, 0.05);
    EXPECT_LT(worst, 0.3);
  }
}

TEST(SurfDescriptorTest, RotatingTheImageBy90DegreesRotatesKeypointsAndKeepsDescriptors) {
  // 128 x 96: both sides divisible by 8, so the octave grids map onto each other.
  const cv::Mat image = BlobTexture(128, 96, 33);
  cv::Mat rotated;
  cv::rotate(image, rotated, cv::ROTATE_90_CLOCKWISE);  // (x, y) -> (H - 1 - y, x)
  SurfOptions options;
  StatusOr<SurfFeatures> a = DetectAndDescribeSurf(image, options);
  StatusOr<SurfFeatures> b = DetectAndDescribeSurf(rotated, options);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_GT(a->keypoints.size(), 30u);
  int matched = 0;
  for (size_t i = 0; i < a->keypoints.size(); ++i) {
    const SurfKeypoint& k = a->keypoints[i];
    const double x = image.rows - 1 - k.y;
    const double y = k.x;
    for (size_t j = 0; j < b->keypoints.size(); ++j) {
      const SurfKeypoint& q = b->keypoints[j];
      if (std::hypot(q.x - x, q.y - y) > 1e-3 || std::abs(q.size - k.size) > 1e-3) continue;
      ++matched;
      EXPECT_EQ(q.laplacian, k.laplacian);
      EXPECT_NEAR(std::remainder(q.angle - (k.angle + kPi / 2), 2 * kPi), 0.0, 1e-3);
      EXPECT_LT(Distance(a->descriptors, static_cast<int>(i), b->descriptors, static_cast<int>(j)),
                1e-3);
    }
  }
  EXPECT_EQ(matched, static_cast<int>(a->keypoints.size()));
  EXPECT_EQ(a->keypoints.size(), b->keypoints.size());
}

TEST(SurfDescriptorTest, DescriptorsAreDistinctiveUnderNoise) {
  // The image and a copy with pixel noise (sigma 0.01), described at the same keypoints: each
  // keypoint's nearest descriptor in the noisy copy is its own, and the others are far.
  const cv::Mat image = BlobTexture(128, 96, 44);
  cv::Mat noisy = image.clone();
  std::mt19937 rng(45);
  std::normal_distribution<float> noise(0.0f, 0.01f);
  for (int y = 0; y < noisy.rows; ++y) {
    for (int x = 0; x < noisy.cols; ++x) noisy.at<float>(y, x) += noise(rng);
  }
  StatusOr<SurfFeatures> fa = DetectAndDescribeSurf(image, SurfOptions());
  ASSERT_TRUE(fa.ok());
  ASSERT_GT(fa->keypoints.size(), 30u);
  const IntegralImage ib = Integral(noisy);
  std::vector<SurfKeypoint> kps = fa->keypoints;
  AssignSurfOrientations(ib, false, &kps);
  const cv::Mat db = ComputeSurfDescriptors(ib, kps);
  int correct = 0;
  double own = 0, second = 0;
  for (int i = 0; i < db.rows; ++i) {
    int best = -1;
    double d1 = 1e9, d2 = 1e9;
    for (int j = 0; j < fa->descriptors.rows; ++j) {
      const double d = Distance(db, i, fa->descriptors, j);
      if (d < d1) {
        d2 = d1;
        d1 = d;
        best = j;
      } else if (d < d2) {
        d2 = d;
      }
    }
    correct += best == i;
    own += Distance(db, i, fa->descriptors, i) / db.rows;
    second += d2 / db.rows;
  }
  EXPECT_GE(correct, db.rows * 95 / 100);
  EXPECT_LT(own, 0.1);
  EXPECT_GT(second, 3 * own);
}

}  // namespace
}  // namespace noctua
