#include "core/models/perceptual_loss.h"

#include <cmath>

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <gtest/gtest.h>

#include "tests/models/test_util.h"

namespace noctua {
namespace {

// Hand Gram: G[c][d] = sum over pixels f[c] f[d].
double HandGram(const at::Tensor& f, int64_t b, int64_t c, int64_t d) {
  auto a = f.accessor<double, 4>();
  double s = 0;
  for (int64_t y = 0; y < f.size(2); ++y)
    for (int64_t x = 0; x < f.size(3); ++x) s += a[b][c][y][x] * a[b][d][y][x];
  return s;
}

Vgg16Taps SmallTaps(uint64_t seed, int64_t batch) {
  Vgg16Taps t;
  t.relu1_2 = testing::Rand({batch, 3, 4, 5}, seed, 0, 1, at::kDouble);
  t.relu2_2 = testing::Rand({batch, 4, 2, 3}, seed + 1, 0, 1, at::kDouble);
  t.relu3_3 = testing::Rand({batch, 2, 3, 3}, seed + 2, 0, 1, at::kDouble);
  t.relu4_3 = testing::Rand({batch, 5, 1, 2}, seed + 3, 0, 1, at::kDouble);
  return t;
}

TEST(PerceptualLossTest, GramMatchesHandLoops) {
  at::Tensor f = testing::Randn({2, 3, 4, 5}, 1, at::kDouble);
  at::Tensor G = GramMatrix(f);
  ASSERT_TRUE(G.sizes().equals({2, 3, 3}));
  auto g = G.accessor<double, 3>();
  for (int b = 0; b < 2; ++b)
    for (int c = 0; c < 3; ++c)
      for (int d = 0; d < 3; ++d) EXPECT_NEAR(g[b][c][d], HandGram(f, b, c, d), 1e-12);
}

TEST(PerceptualLossTest, ContentLossIsTheMeanSquaredRelu33Difference) {
  Vgg16Taps a = SmallTaps(10, 2), b = SmallTaps(20, 2);
  StatusOr<at::Tensor> l = ContentLoss(a, b);
  ASSERT_TRUE(l.ok()) << l.status();
  auto x = a.relu3_3.accessor<double, 4>(), y = b.relu3_3.accessor<double, 4>();
  double s = 0;
  int n = 0;
  for (int i = 0; i < 2; ++i)
    for (int c = 0; c < 2; ++c)
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 3; ++k, ++n) s += (x[i][c][r][k] - y[i][c][r][k]) * (x[i][c][r][k] - y[i][c][r][k]);
  EXPECT_NEAR(l->item<double>(), s / n, 1e-12);
  Vgg16Taps bad = b;
  bad.relu3_3 = at::zeros({2, 2, 3, 4}, at::kDouble);
  EXPECT_FALSE(ContentLoss(a, bad).ok());
}

TEST(PerceptualLossTest, StyleLossMatchesHandComputationForBothPowers) {
  Vgg16Taps a = SmallTaps(30, 2), s = SmallTaps(40, 2);
  for (int power : {1, 2}) {
    StatusOr<at::Tensor> l = StyleLoss(a, s, power);
    ASSERT_TRUE(l.ok()) << l.status();
    double total = 0;
    for (int b = 0; b < 2; ++b) {
      for (const auto& [fa, fs] : {std::make_pair(a.relu1_2, s.relu1_2),
                                   std::make_pair(a.relu2_2, s.relu2_2),
                                   std::make_pair(a.relu3_3, s.relu3_3),
                                   std::make_pair(a.relu4_3, s.relu4_3)}) {
        const double hwc = static_cast<double>(fa.size(1) * fa.size(2) * fa.size(3));
        double sq = 0;
        for (int c = 0; c < fa.size(1); ++c)
          for (int d = 0; d < fa.size(1); ++d) {
            const double diff = (HandGram(fa, b, c, d) - HandGram(fs, b, c, d)) / hwc;
            sq += diff * diff;
          }
        total += power == 1 ? std::sqrt(sq) : sq;
      }
    }
    EXPECT_NEAR(l->item<double>(), total / 2, 1e-12) << "power " << power;
  }
  EXPECT_FALSE(StyleLoss(a, s, 3).ok());
}

TEST(PerceptualLossTest, StyleImageOfBatchOneBroadcastsAndEqualImagesGiveZero) {
  Vgg16Taps a = SmallTaps(50, 2), s1 = SmallTaps(60, 1);
  Vgg16Taps s2 = s1;
  s2.relu1_2 = s1.relu1_2.repeat({2, 1, 1, 1});
  s2.relu2_2 = s1.relu2_2.repeat({2, 1, 1, 1});
  s2.relu3_3 = s1.relu3_3.repeat({2, 1, 1, 1});
  s2.relu4_3 = s1.relu4_3.repeat({2, 1, 1, 1});
  EXPECT_NEAR(StyleLoss(a, s1)->item<double>(), StyleLoss(a, s2)->item<double>(), 1e-12);
  EXPECT_LT(StyleLoss(a, a)->item<double>(), 1e-14);
}

TEST(PerceptualLossTest, LossNetworkNormalisesWithImageNetStatistics) {
  LossNetwork net;
  c10::NoGradGuard g;
  at::Tensor x = testing::Rand({1, 3, 16, 24}, 3);
  const at::Tensor mean = at::tensor({0.485f, 0.456f, 0.406f}).view({1, 3, 1, 1});
  const at::Tensor std = at::tensor({0.229f, 0.224f, 0.225f}).view({1, 3, 1, 1});
  Vgg16Taps a = net->forward(x);
  Vgg16Taps b = net->vgg().forward((x - mean) / std);
  EXPECT_LE(testing::MaxAbsDiff(a.relu4_3, b.relu4_3), 1e-6);
  EXPECT_LE(testing::MaxAbsDiff(a.relu1_2, b.relu1_2), 1e-6);
}

TEST(PerceptualLossTest, LossesFlowIntoTheTransformedImageOnly) {
  StatusOr<ResolvedVgg16Weights> w = ResolveVgg16Weights(Vgg16Options{});
  ASSERT_TRUE(w.ok());
  StatusOr<LossNetwork> net = MakeLossNetwork(*w);
  ASSERT_TRUE(net.ok());
  at::Tensor target = testing::Rand({2, 3, 16, 24}, 4);
  at::Tensor source = testing::Rand({2, 3, 16, 24}, 5);
  at::Tensor out = testing::Rand({2, 3, 16, 24}, 6).set_requires_grad(true);
  StatusOr<PerceptualLosses> l = ComputePerceptualLosses(**net, out, target, source, 1);
  ASSERT_TRUE(l.ok()) << l.status();
  EXPECT_GT(l->style.item<double>(), 0);
  EXPECT_GT(l->content.item<double>(), 0);
  (l->style + l->content).backward();
  ASSERT_TRUE(out.grad().defined());
  EXPECT_TRUE(testing::AllFinite(out.grad()));
  EXPECT_GT(out.grad().abs().sum().item<double>(), 0);
  for (const at::Tensor& p : (*net)->parameters()) EXPECT_FALSE(p.grad().defined());
  // The content loss vanishes when the output is the target image.
  StatusOr<PerceptualLosses> same = ComputePerceptualLosses(**net, target, target, source, 2);
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->content.item<double>(), 0.0);
  EXPECT_FALSE(ComputePerceptualLosses(**net, out, target, testing::Rand({2, 3, 12, 24}, 1)).ok());
}

}  // namespace
}  // namespace noctua
