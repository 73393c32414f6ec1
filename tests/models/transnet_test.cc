#include "core/models/transnet.h"

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <gtest/gtest.h>

#include "core/models/tensor_checks.h"
#include "tests/models/test_util.h"

namespace noctua {
namespace {

int64_t NumParams(torch::nn::Module& m) {
  int64_t n = 0;
  for (const at::Tensor& p : m.parameters()) n += p.numel();
  return n;
}

TEST(TransNetTest, ParameterCountIsTheTableOfMethodSection2) {
  TransNet net;
  auto conv = [](int64_t in, int64_t out, int64_t k) { return in * out * k * k + out; };
  const int64_t in_norm = 2 * (32 + 64 + 128) + 5 * 2 * 2 * 128 + 2 * (64 + 32);
  const int64_t expected = conv(3, 32, 9) + conv(32, 64, 3) + conv(64, 128, 3) +
                           10 * conv(128, 128, 3) + conv(128, 64, 3) + conv(64, 32, 3) +
                           conv(32, 3, 9) + in_norm;
  EXPECT_EQ(NumParams(*net), expected);
}

TEST(TransNetTest, KeepsTheSizeAndMapsIntoTheUnitRange) {
  for (TransNetOutput mode : {TransNetOutput::kSigmoid, TransNetOutput::kClamp}) {
    TransNet net(mode);
    // 36 x 20: a multiple of 4 that is not a multiple of 8.
    at::Tensor x = testing::Rand({2, 3, 20, 36}, 3);
    at::Tensor y = net->forward(x);
    EXPECT_TRUE(y.sizes().equals({2, 3, 20, 36}));
    EXPECT_GE(y.min().item<double>(), 0.0);
    EXPECT_LE(y.max().item<double>(), 1.0);
    EXPECT_TRUE(CheckImageBatch(x, "x", 3, 4).ok());
  }
  EXPECT_FALSE(CheckImageBatch(testing::Rand({1, 3, 22, 36}, 1), "x", 3, 4).ok());
}

TEST(TransNetTest, GradientsReachEveryParameterAndAreFinite) {
  TransNet net;
  at::Tensor x = testing::Rand({1, 3, 16, 24}, 4).set_requires_grad(true);
  at::Tensor y = net->forward(x);
  (y * testing::Randn(y.sizes(), 5)).sum().backward();
  ASSERT_TRUE(x.grad().defined());
  EXPECT_TRUE(testing::AllFinite(x.grad()));
  for (const auto& p : net->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(testing::AllFinite(p.value().grad())) << p.key();
    EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
  }
}

TEST(TransNetTest, InstanceNormMatchesAHandComputation) {
  InstanceNorm norm(3);
  {
    c10::NoGradGuard g;
    norm->weight.copy_(at::tensor({1.0f, 2.0f, -1.0f}));
    norm->bias.copy_(at::tensor({0.0f, 0.5f, 3.0f}));
  }
  at::Tensor x = testing::Randn({2, 3, 5, 4}, 6, at::kDouble);
  at::Tensor y = norm->forward(x.to(at::kFloat)).to(at::kDouble);
  const double w[] = {1, 2, -1}, b[] = {0, 0.5, 3};
  for (int n = 0; n < 2; ++n) {
    for (int c = 0; c < 3; ++c) {
      at::Tensor s = x[n][c];
      const double mean = s.mean().item<double>();
      const double var = (s - mean).pow(2).mean().item<double>();
      at::Tensor expect = (s - mean) / std::sqrt(var + 1e-5) * w[c] + b[c];
      EXPECT_LE(testing::MaxAbsDiff(y[n][c], expect), 1e-5);
    }
  }
}

TEST(TransNetTest, ClampModeIsAPlainClamp) {
  // Same weights, two output modes: clamp(h) vs sigmoid(h) of the same pre-activation h.
  TransNet a(TransNetOutput::kClamp), b(TransNetOutput::kSigmoid);
  {
    c10::NoGradGuard g;
    auto pa = a->parameters(), pb = b->parameters();
    for (size_t i = 0; i < pa.size(); ++i) pb[i].copy_(pa[i]);
  }
  c10::NoGradGuard g;
  at::Tensor x = testing::Rand({1, 3, 16, 16}, 7);
  at::Tensor ya = a->forward(x), yb = b->forward(x);
  at::Tensor h = at::log(yb / (1 - yb));  // logit recovers the pre-activation
  EXPECT_LE(testing::MaxAbsDiff(ya, at::clamp(h, 0, 1)), 1e-4);
}

}  // namespace
}  // namespace noctua
