#include "core/features/surf_filters.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "core/features/integral_image.h"

namespace noctua {
namespace {

// {x0, y0, x1, y1, sign}: OpenCV's published 9 x 9 patterns (SURF_HAAR_SIZE0), the reference
// geometry for size 9.
struct RefBox {
  int x0, y0, x1, y1, sign;
};

void ExpectBoxes(const std::vector<SurfBox>& got, const std::vector<RefBox>& want, int scale) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ(got[i].x0, want[i].x0 * scale);
    EXPECT_EQ(got[i].y0, want[i].y0 * scale);
    EXPECT_EQ(got[i].x1, want[i].x1 * scale);
    EXPECT_EQ(got[i].y1, want[i].y1 * scale);
    const double area = (got[i].x1 - got[i].x0) * (got[i].y1 - got[i].y0);
    const double lobe = want[i].sign;
    EXPECT_DOUBLE_EQ(got[i].weight * area, lobe) << "box " << i;
  }
}

TEST(SurfFiltersTest, Size9MatchesTheReferencePatterns) {
  StatusOr<HessianFilter> f = MakeHessianFilter(9);
  ASSERT_TRUE(f.ok());
  ExpectBoxes(f->dxx, {{0, 2, 3, 7, 1}, {3, 2, 6, 7, -2}, {6, 2, 9, 7, 1}}, 1);
  ExpectBoxes(f->dyy, {{2, 0, 7, 3, 1}, {2, 3, 7, 6, -2}, {2, 6, 7, 9, 1}}, 1);
  ExpectBoxes(f->dxy, {{1, 1, 4, 4, 1}, {5, 1, 8, 4, -1}, {1, 5, 4, 8, -1}, {5, 5, 8, 8, 1}}, 1);
}

TEST(SurfFiltersTest, OctavesReplicateTheBaseFilter) {
  StatusOr<HessianFilter> f = MakeHessianFilter(36);  // 9 at octave 2
  ASSERT_TRUE(f.ok());
  ExpectBoxes(f->dxx, {{0, 2, 3, 7, 1}, {3, 2, 6, 7, -2}, {6, 2, 9, 7, 1}}, 4);
  ExpectBoxes(f->dxy, {{1, 1, 4, 4, 1}, {5, 1, 8, 4, -1}, {1, 5, 4, 8, -1}, {5, 5, 8, 8, 1}}, 4);
}

TEST(SurfFiltersTest, LargerBaseSizesFollowBay) {
  // L = 15: lobes l0 = 5 wide, 2 l0 - 1 = 9 tall; Dxy squares 5 x 5 around the centre (7, 7).
  StatusOr<HessianFilter> f = MakeHessianFilter(15);
  ASSERT_TRUE(f.ok());
  ExpectBoxes(f->dxx, {{0, 3, 5, 12, 1}, {5, 3, 10, 12, -2}, {10, 3, 15, 12, 1}}, 1);
  ExpectBoxes(f->dxy, {{2, 2, 7, 7, 1}, {8, 2, 13, 7, -1}, {2, 8, 7, 13, -1}, {8, 8, 13, 13, 1}},
              1);
  // Every filter of the four octaves is symmetric about its centre and inside its L x L square.
  for (int octave = 0; octave < 4; ++octave) {
    for (int layer = 0; layer < 5; ++layer) {
      const int L = (9 + 6 * layer) << octave;
      StatusOr<HessianFilter> g = MakeHessianFilter(L);
      ASSERT_TRUE(g.ok()) << L;
      for (const auto* boxes : {&g->dxx, &g->dyy, &g->dxy}) {
        double weighted_area = 0;
        for (const SurfBox& b : *boxes) {
          EXPECT_GE(b.x0, 0);
          EXPECT_GE(b.y0, 0);
          EXPECT_LE(b.x1, L);
          EXPECT_LE(b.y1, L);
          weighted_area += b.weight * (b.x1 - b.x0) * (b.y1 - b.y0);
          // The mirror image of each box about the centre is a box of the same filter.
          bool mirrored = false;
          for (const SurfBox& m : *boxes) {
            mirrored |= m.x0 == L - b.x1 && m.x1 == L - b.x0 && m.y0 == L - b.y1 &&
                        m.y1 == L - b.y0 && m.weight == b.weight;
          }
          EXPECT_TRUE(mirrored) << "L " << L;
        }
        EXPECT_NEAR(weighted_area, 0.0, 1e-12) << "L " << L;  // zero response to a constant
      }
    }
  }
}

TEST(SurfFiltersTest, RejectsOtherSizes) {
  for (int size : {0, -9, 8, 10, 12, 24, 20}) {
    EXPECT_EQ(MakeHessianFilter(size).status().code(), StatusCode::kInvalidArgument) << size;
  }
  EXPECT_NEAR(SurfScaleFromSize(9), 1.2, 1e-15);
  EXPECT_NEAR(SurfHessianDeterminant(2, 3, 1), 6 - 0.81, 1e-15);
}

// Brute-force area integral of the border-replicated image over a real box.
double BruteArea(const cv::Mat& im, double x0, double y0, double x1, double y1) {
  double sum = 0;
  const int pad = 8;
  for (int y = -pad; y < im.rows + pad; ++y) {
    const double oy = std::max(0.0, std::min(y1, y + 0.5) - std::max(y0, y - 0.5));
    if (oy <= 0) continue;
    for (int x = -pad; x < im.cols + pad; ++x) {
      const double ox = std::max(0.0, std::min(x1, x + 0.5) - std::max(x0, x - 0.5));
      if (ox <= 0) continue;
      const int cx = std::clamp(x, 0, im.cols - 1);
      const int cy = std::clamp(y, 0, im.rows - 1);
      sum += ox * oy * im.at<float>(cy, cx);
    }
  }
  return sum;
}

TEST(IntegralImageTest, ExactForIntegerAndFractionalBoxesAndReplicatesBorders) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> value(0, 1);
  cv::Mat im(11, 13, CV_32FC1);
  for (int y = 0; y < im.rows; ++y) {
    for (int x = 0; x < im.cols; ++x) im.at<float>(y, x) = value(rng);
  }
  StatusOr<IntegralImage> ii = IntegralImage::Create(im);
  ASSERT_TRUE(ii.ok());
  // Integer boxes.
  double s = 0;
  for (int y = 2; y < 7; ++y) {
    for (int x = 3; x < 10; ++x) s += im.at<float>(y, x);
  }
  EXPECT_NEAR(ii->BoxSum(3, 2, 10, 7), s, 1e-9);
  double total = 0;
  for (int y = 0; y < im.rows; ++y) {
    for (int x = 0; x < im.cols; ++x) total += im.at<float>(y, x);
  }
  EXPECT_NEAR(ii->BoxSum(-4, -4, 40, 40), total, 1e-9);  // clipped
  // Real boxes, inside, straddling and outside the image.
  std::uniform_real_distribution<double> coord(-5, 17);
  for (int i = 0; i < 200; ++i) {
    double x0 = coord(rng), x1 = coord(rng), y0 = coord(rng), y1 = coord(rng);
    if (x1 < x0) std::swap(x0, x1);
    if (y1 < y0) std::swap(y0, y1);
    EXPECT_NEAR(ii->AreaIntegral(x0, y0, x1, y1), BruteArea(im, x0, y0, x1, y1), 1e-9)
        << x0 << " " << y0 << " " << x1 << " " << y1;
  }
}

TEST(IntegralImageTest, GreyConversions) {
  cv::Mat rgb(2, 2, CV_8UC3, cv::Scalar(200, 100, 50));  // R, G, B
  StatusOr<cv::Mat> g = ToGreyFloat(rgb);
  ASSERT_TRUE(g.ok());
  EXPECT_NEAR(g->at<float>(0, 0), (0.299 * 200 + 0.587 * 100 + 0.114 * 50) / 255.0, 1e-5);
  StatusOr<cv::Mat> g8 = ToGrey8(rgb);
  ASSERT_TRUE(g8.ok());
  EXPECT_EQ(g8->at<uint8_t>(1, 1), 124);  // 0.299 200 + 0.587 100 + 0.114 50 = 124.2
  cv::Mat f(1, 1, CV_32FC1, cv::Scalar(0.5));
  StatusOr<cv::Mat> f8 = ToGrey8(f);
  ASSERT_TRUE(f8.ok());
  EXPECT_EQ(f8->at<uint8_t>(0, 0), 128);
  EXPECT_EQ(ToGreyFloat(cv::Mat()).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ToGreyFloat(cv::Mat(2, 2, CV_16UC1)).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(IntegralImage::Create(cv::Mat(2, 2, CV_8UC1)).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace noctua
