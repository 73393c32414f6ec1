#include "core/features/dense_surf_torch.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/features/integral_image.h"
#include "core/features/surf_descriptor.h"
#include "core/features/surf_detector.h"
#include "tests/surf/synthetic_scene.h"

namespace noctua {
namespace {

// A CV_32F image with blobs of many sizes plus pixel noise.
cv::Mat TexturedImage(int width, int height, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, width), uy(0, height), us(1.0, 4.0), ua(-0.3, 0.3);
  std::vector<testing::Blob> blobs;
  for (int i = 0; i < width * height / 40; ++i)
    blobs.push_back({ux(rng), uy(rng), us(rng), ua(rng)});
  cv::Mat image = testing::RenderBlobs(width, height, 0.5, blobs);
  std::uniform_real_distribution<float> noise(-0.02f, 0.02f);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) image.at<float>(y, x) += noise(rng);
  }
  return image;
}

at::Tensor ToTensor(const cv::Mat& image, at::ScalarType type) {
  at::Tensor t = at::empty({1, 1, image.rows, image.cols}, at::kFloat);
  std::memcpy(t.data_ptr<float>(), image.ptr<float>(), sizeof(float) * image.total());
  return t.to(type);
}

// Mean of image pixels x0 <= x < x1, y0 <= y < y1 by explicit loops.
double LoopMean(const cv::Mat& im, int x0, int y0, int x1, int y1) {
  double s = 0;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) s += im.at<float>(y, x);
  }
  return s / ((x1 - x0) * (y1 - y0));
}

// det(H) of the size-L filter (octave 1, L = 3 l0) centred at pixel (x, y), written from Bay et
// al.'s description: Dxx lobes l0 wide and 2 l0 - 1 tall with weights 1, -2, 1; Dxy four l0 x l0
// squares around a one-pixel cross.
double LoopDet(const cv::Mat& im, int L, int x, int y) {
  const int l0 = L / 3;
  const int h = l0 - 1;  // half height of a Dxx lobe: rows y - h .. y + h
  const int r = l0 / 2;  // half width of the centre lobe
  const double dxx = LoopMean(im, x - r - l0, y - h, x - r, y + h + 1) -
                     2 * LoopMean(im, x - r, y - h, x + r + 1, y + h + 1) +
                     LoopMean(im, x + r + 1, y - h, x + r + 1 + l0, y + h + 1);
  const double dyy = LoopMean(im, x - h, y - r - l0, x + h + 1, y - r) -
                     2 * LoopMean(im, x - h, y - r, x + h + 1, y + r + 1) +
                     LoopMean(im, x - h, y + r + 1, x + h + 1, y + r + 1 + l0);
  const double dxy = LoopMean(im, x - l0, y - l0, x, y) -
                     LoopMean(im, x + 1, y - l0, x + 1 + l0, y) -
                     LoopMean(im, x - l0, y + 1, x, y + 1 + l0) +
                     LoopMean(im, x + 1, y + 1, x + 1 + l0, y + 1 + l0);
  return dxx * dyy - 0.81 * dxy * dxy;
}

TEST(DenseSurfTest, DetectorMapEqualsBoxFilterResponses) {
  const cv::Mat image = TexturedImage(48, 40, 3);
  DenseSurfOptions options;  // sizes 9, 15, 21, 27
  StatusOr<at::Tensor> map = DenseSurfDetectorMap(ToTensor(image, at::kDouble), options);
  ASSERT_TRUE(map.ok()) << map.status();
  ASSERT_EQ(map->sizes(), (std::vector<int64_t>{1, 4, 40, 48}));
  auto m = map->accessor<double, 4>();
  StatusOr<IntegralImage> ii = IntegralImage::Create(image);
  ASSERT_TRUE(ii.ok());
  int checked = 0;
  double max_abs = 0;
  for (size_t k = 0; k < options.detector_sizes.size(); ++k) {
    const int L = options.detector_sizes[k];
    StatusOr<HessianFilter> filter = MakeHessianFilter(L);
    ASSERT_TRUE(filter.ok());
    const int half = (L - 1) / 2;
    for (int y = half; y + half < image.rows; ++y) {
      for (int x = half; x + half < image.cols; ++x) {
        const double loop = LoopDet(image, L, x, y);
        const double classical = ComputeHessianResponse(*ii, *filter, x - half, y - half).det;
        const double dense = m[0][static_cast<int64_t>(k)][y][x];
        ASSERT_NEAR(dense, loop, 1e-12) << "L " << L << " at " << x << ", " << y;
        ASSERT_NEAR(classical, loop, 1e-12) << "L " << L << " at " << x << ", " << y;
        max_abs = std::max(max_abs, std::abs(loop));
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 2000);
  EXPECT_GT(max_abs, 1e-3);  // the responses are not trivially zero
}

TEST(DenseSurfTest, FloatDetectorMapCloseToDouble) {
  const cv::Mat image = TexturedImage(64, 48, 4);
  DenseSurfOptions options;
  StatusOr<at::Tensor> f = DenseSurfDetectorMap(ToTensor(image, at::kFloat), options);
  StatusOr<at::Tensor> d = DenseSurfDetectorMap(ToTensor(image, at::kDouble), options);
  ASSERT_TRUE(f.ok() && d.ok());
  const double scale = d->abs().max().item<double>();
  EXPECT_LT((f->to(at::kDouble) - *d).abs().max().item<double>(), 1e-5 * scale + 1e-7);
}

// The dense descriptor at pixel (x, y) is the classical upright descriptor at (x, y) with scale s,
// computed independently (integral image, exact area integrals, border replicate).
TEST(DenseSurfTest, DescriptorMapEqualsClassicalUprightDescriptor) {
  const cv::Mat image = TexturedImage(56, 44, 5);
  StatusOr<IntegralImage> ii = IntegralImage::Create(image);
  ASSERT_TRUE(ii.ok());
  for (int s : {2, 4}) {
    DenseSurfOptions options;
    options.descriptor_scale = s;
    options.normalize_descriptor = false;
    StatusOr<at::Tensor> map = DenseSurfDescriptorMap(ToTensor(image, at::kDouble), options);
    ASSERT_TRUE(map.ok()) << map.status();
    ASSERT_EQ(map->sizes(), (std::vector<int64_t>{1, 64, 44, 56}));
    auto m = map->accessor<double, 4>();
    // Interior, edge and corner pixels (the replicated border is part of the definition).
    for (auto [x, y] :
         std::vector<std::pair<int, int>>{{28, 22}, {10, 30}, {0, 0}, {55, 43}, {3, 40}, {50, 2}}) {
      float classical[kSurfDescriptorSize];
      ComputeSurfDescriptor(*ii, x, y, s, 0.0, classical);
      double norm = 0;
      for (int c = 0; c < 64; ++c) norm += m[0][c][y][x] * m[0][c][y][x];
      norm = std::sqrt(norm);
      ASSERT_GT(norm, 1e-3);
      for (int c = 0; c < 64; ++c) {
        EXPECT_NEAR(m[0][c][y][x] / norm, classical[c], 2e-6)
            << "s " << s << " pixel " << x << ", " << y << " channel " << c;
      }
    }
  }
}

TEST(DenseSurfTest, NormalizationUsesEpsilon) {
  const at::Tensor image = ToTensor(TexturedImage(32, 32, 6), at::kDouble);
  DenseSurfOptions raw_options;
  raw_options.normalize_descriptor = false;
  DenseSurfOptions options;
  options.normalize_eps = 0.05;
  StatusOr<at::Tensor> raw = DenseSurfDescriptorMap(image, raw_options);
  StatusOr<at::Tensor> normalized = DenseSurfDescriptorMap(image, options);
  ASSERT_TRUE(raw.ok() && normalized.ok());
  auto r = raw->accessor<double, 4>();
  auto n = normalized->accessor<double, 4>();
  for (int y : {0, 13, 31}) {
    for (int x : {0, 17, 31}) {
      double sq = 0;
      for (int c = 0; c < 64; ++c) sq += r[0][c][y][x] * r[0][c][y][x];
      for (int c = 0; c < 64; ++c) {
        EXPECT_NEAR(n[0][c][y][x], r[0][c][y][x] / std::sqrt(sq + 0.05 * 0.05), 1e-12);
      }
    }
  }
}

TEST(DenseSurfTest, RgbInputUsesBt601Grey) {
  at::manual_seed(1);
  const at::Tensor rgb = at::rand({2, 3, 24, 32}, at::kDouble);
  const at::Tensor grey =
      0.299 * rgb.narrow(1, 0, 1) + 0.587 * rgb.narrow(1, 1, 1) + 0.114 * rgb.narrow(1, 2, 1);
  DenseSurfOptions options;
  StatusOr<at::Tensor> a = DenseSurfDetectorMap(rgb, options);
  StatusOr<at::Tensor> b = DenseSurfDetectorMap(grey, options);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT((*a - *b).abs().max().item<double>(), 1e-12);
  StatusOr<at::Tensor> c = DenseSurfDescriptorMap(rgb, options);
  StatusOr<at::Tensor> d = DenseSurfDescriptorMap(grey, options);
  ASSERT_TRUE(c.ok() && d.ok());
  EXPECT_LT((*c - *d).abs().max().item<double>(), 1e-12);
}

TEST(DenseSurfTest, LossIsZeroForIdenticalAndBrightnessShiftedImages) {
  const at::Tensor a = ToTensor(TexturedImage(40, 32, 7), at::kDouble) * 0.8;
  DenseSurfOptions options;
  StatusOr<DenseSurfLoss> same = DenseSurfL1Loss(a, a.clone(), options);
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->total.item<double>(), 0.0);
  // Box filters and Haar wavelets sum to zero: a brightness offset changes nothing.
  StatusOr<DenseSurfLoss> shifted = DenseSurfL1Loss(a, a + 0.1, options);
  ASSERT_TRUE(shifted.ok());
  EXPECT_LT(shifted->total.item<double>(), 1e-12);
  // A different image does change both terms.
  const at::Tensor b = ToTensor(TexturedImage(40, 32, 8), at::kDouble);
  StatusOr<DenseSurfLoss> other = DenseSurfL1Loss(a, b, options);
  ASSERT_TRUE(other.ok());
  EXPECT_GT(other->detector.item<double>(), 1e-3);
  EXPECT_GT(other->descriptor.item<double>(), 1e-2);
  EXPECT_NEAR(other->total.item<double>(),
              other->detector.item<double>() + other->descriptor.item<double>(), 1e-12);
}

// The gradient of the loss with respect to the first image: finite everywhere, and equal to
// central finite differences at sampled pixels.
TEST(DenseSurfTest, LossGradientMatchesFiniteDifferences) {
  const at::Tensor b = ToTensor(TexturedImage(28, 24, 9), at::kDouble);
  at::Tensor a = ToTensor(TexturedImage(28, 24, 10), at::kDouble);
  a.requires_grad_(true);
  DenseSurfOptions options;
  options.detector_sizes = {9, 15};
  StatusOr<DenseSurfLoss> loss = DenseSurfL1Loss(a, b, options);
  ASSERT_TRUE(loss.ok()) << loss.status();
  loss->total.backward();
  const at::Tensor grad = a.grad();
  ASSERT_TRUE(grad.defined());
  EXPECT_TRUE(at::isfinite(grad).all().item<bool>());
  EXPECT_GT(grad.abs().max().item<double>(), 0.0);

  const at::Tensor base = a.detach();
  auto g = grad.accessor<double, 4>();
  const double h = 1e-6;
  for (auto [x, y] : std::vector<std::pair<int, int>>{{14, 12}, {0, 0}, {27, 5}, {6, 23}}) {
    at::Tensor plus = base.clone(), minus = base.clone();
    plus.index_put_({0, 0, y, x}, base.index({0, 0, y, x}) + h);
    minus.index_put_({0, 0, y, x}, base.index({0, 0, y, x}) - h);
    StatusOr<DenseSurfLoss> lp = DenseSurfL1Loss(plus, b, options);
    StatusOr<DenseSurfLoss> lm = DenseSurfL1Loss(minus, b, options);
    ASSERT_TRUE(lp.ok() && lm.ok());
    const double fd = (lp->total.item<double>() - lm->total.item<double>()) / (2 * h);
    EXPECT_NEAR(g[0][0][y][x], fd, 1e-6 + 1e-4 * std::abs(fd)) << "pixel " << x << ", " << y;
  }
}

TEST(DenseSurfTest, FloatGradientsFiniteOnFlatImages) {
  // Flat regions: zero wavelet responses, where |.| and the normalisation are least smooth.
  at::Tensor a = at::full({1, 3, 32, 32}, 0.5, at::kFloat);
  a.requires_grad_(true);
  const at::Tensor b = at::rand({1, 3, 32, 32}, at::kFloat);
  StatusOr<DenseSurfLoss> loss = DenseSurfL1Loss(a, b, DenseSurfOptions());
  ASSERT_TRUE(loss.ok());
  loss->total.backward();
  EXPECT_TRUE(at::isfinite(a.grad()).all().item<bool>());
}

TEST(DenseSurfTest, RejectsBadInputs) {
  DenseSurfOptions options;
  EXPECT_EQ(DenseSurfDetectorMap(at::zeros({1, 2, 8, 8}), options).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(DenseSurfDescriptorMap(at::zeros({8, 8}), options).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(DenseSurfDetectorMap(at::zeros({1, 1, 8, 8}, at::kInt), options).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      DenseSurfL1Loss(at::zeros({1, 1, 8, 8}), at::zeros({1, 1, 8, 9}), options).status().code(),
      StatusCode::kInvalidArgument);
  options.descriptor_scale = 3;
  EXPECT_EQ(DenseSurfDescriptorMap(at::zeros({1, 1, 8, 8}), options).status().code(),
            StatusCode::kInvalidArgument);
  options = DenseSurfOptions();
  options.detector_sizes = {10};
  EXPECT_EQ(DenseSurfDetectorMap(at::zeros({1, 1, 8, 8}), options).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace noctua
