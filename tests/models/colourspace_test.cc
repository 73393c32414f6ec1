#include "core/models/colourspace.h"

#include <cmath>

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <gtest/gtest.h>

#include "tests/models/test_util.h"

namespace noctua {
namespace {

TEST(ColourspaceTest, SumLogImageAndPostProcessingMatchHandComputation) {
  at::Tensor rgb = testing::Rand({1, 3, 4, 5}, 1, 0.0, 1.0, at::kDouble);
  rgb[0][1][2][3] = 0.0;  // clamped to 1e-3 before the log
  at::Tensor a = at::tensor({0.5, -0.3, 0.2}, at::kDouble);
  at::Tensor g = SumLogImage(rgb, a);
  ASSERT_TRUE(g.sizes().equals({1, 1, 4, 5}));
  auto x = rgb.accessor<double, 4>();
  std::vector<double> hand;
  for (int v = 0; v < 4; ++v)
    for (int u = 0; u < 5; ++u) {
      double s = 0;
      for (int c = 0; c < 3; ++c) s += a[c].item<double>() * std::log(std::max(x[0][c][v][u], 1e-3));
      EXPECT_NEAR(g[0][0][v][u].item<double>(), s, 1e-12);
      hand.push_back(s);
    }
  double mean = 0, var = 0;
  for (double h : hand) mean += h / hand.size();
  for (double h : hand) var += (h - mean) * (h - mean) / hand.size();
  at::Tensor p = PostProcessGrey(g);
  for (int v = 0; v < 4; ++v)
    for (int u = 0; u < 5; ++u) {
      const double n = (hand[v * 5 + u] - mean) / std::sqrt(var + 1e-5) / 3.0;
      EXPECT_NEAR(p[0][0][v][u].item<double>(), std::clamp(n, -1.0, 1.0), 1e-9);
    }
  at::Tensor f = GreyToFeatNetInput(p);
  ASSERT_TRUE(f.sizes().equals({1, 3, 4, 5}));
  EXPECT_TRUE(f[0][0].equal(f[0][2]));
  EXPECT_LE(testing::MaxAbsDiff(f[0][1], (p[0][0] + 1) / 2), 1e-15);
}

TEST(ColourspaceTest, EveryKindMapsIntoRangeForAnySizeWithFiniteGradients) {
  for (ImageTransform kind : {ImageTransform::kSumLog, ImageTransform::kSumLogE,
                              ImageTransform::kMlpE}) {
    StatusOr<Colourspace> cs = MakeColourspace(kind);
    ASSERT_TRUE(cs.ok());
    (*cs)->train();
    for (auto [h, w] : {std::pair<int64_t, int64_t>{48, 64}, {80, 96}}) {
      at::Tensor s = testing::Rand({2, 3, h, w}, 2), t = testing::Rand({2, 3, h, w}, 3) * 0.2;
      GreyPair g = (*cs)->forward(s, t);
      ASSERT_TRUE(g.source.sizes().equals({2, 1, h, w}));
      ASSERT_TRUE(g.target.sizes().equals({2, 1, h, w}));
      for (const at::Tensor& x : {g.source, g.target}) {
        EXPECT_GE(x.min().item<double>(), -1.0);
        EXPECT_LE(x.max().item<double>(), 1.0);
        at::Tensor f = GreyToFeatNetInput(x);
        EXPECT_GE(f.min().item<double>(), 0.0);
        EXPECT_LE(f.max().item<double>(), 1.0);
      }
      if (kind != ImageTransform::kMlpE) {
        // a = a~ / |a~|_1
        EXPECT_NEAR(g.coefficients.abs().sum(-1).max().item<double>(), 1.0, 1e-5);
      } else {
        EXPECT_TRUE(g.coefficients.sizes().equals({2, 3}));
      }
      (g.source * testing::Randn({2, 1, h, w}, 4)).sum().add((g.target).pow(2).sum()).backward();
      for (const auto& p : (*cs)->named_parameters()) {
        ASSERT_TRUE(p.value().grad().defined()) << p.key();
        EXPECT_TRUE(testing::AllFinite(p.value().grad())) << p.key();
        p.value().mutable_grad().zero_();
      }
    }
  }
  EXPECT_FALSE(MakeColourspace(ImageTransform::kTransNet).ok());
}

TEST(ColourspaceTest, SumLogStartsFromSmallCoefficientsAndMlpHasTheTableWidths) {
  Colourspace sumlog(ImageTransform::kSumLog);
  auto params = sumlog->named_parameters();
  ASSERT_EQ(params.size(), 1u);
  EXPECT_LE(params["a_tilde"].abs().max().item<double>(), 0.2);
  Colourspace mlp(ImageTransform::kMlpE);
  int64_t mlp_params = 0;
  for (const auto& p : mlp->named_parameters()) {
    if (p.key().rfind("mlp", 0) == 0 || p.key().rfind("act", 0) == 0) mlp_params += p.value().numel();
  }
  // 1 x 1 convolutions 6-16-16-16-16-16-1 with biases, five one-parameter PReLUs.
  EXPECT_EQ(mlp_params, (6 * 16 + 16) + 4 * (16 * 16 + 16) + (16 + 1) + 5);
}

TEST(ColourspaceTest, SameCoefficientsForBothImagesOfAPair) {
  c10::NoGradGuard g;
  Colourspace cs(ImageTransform::kSumLogE);
  cs->eval();
  at::Tensor s = testing::Rand({1, 3, 48, 64}, 5), t = testing::Rand({1, 3, 48, 64}, 6);
  GreyPair out = cs->forward(s, t);
  at::Tensor a = out.coefficients;
  EXPECT_LE(testing::MaxAbsDiff(out.source, PostProcessGrey(SumLogImage(s, a))), 1e-6);
  EXPECT_LE(testing::MaxAbsDiff(out.target, PostProcessGrey(SumLogImage(t, a))), 1e-6);
}

}  // namespace
}  // namespace noctua
