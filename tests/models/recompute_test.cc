// Activation recomputation: a recomputed region must give the same outputs, the same
// gradients (inputs and parameters) and the same batch-norm statistics as the plain region,
// compared against a second, unrecomputed copy of the same modules.
#include "core/models/recompute.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/csrc/autograd/autograd.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/conv.h>

#include "core/models/featnet.h"
#include "core/models/vgg16.h"
#include "tests/models/test_util.h"

namespace noctua {
namespace {

using testing::MaxAbsDiff;
using testing::Randn;

// conv -> batch norm (training: batch statistics, running statistics updated) -> ReLU.
struct Block {
  // Shared module handles: copies of a Block run the same modules.
  mutable torch::nn::Conv2d conv{torch::nn::Conv2dOptions(3, 4, 3).padding(1)};
  mutable torch::nn::BatchNorm2d bn{4};
  at::Tensor operator()(const at::Tensor& x) const { return at::relu(bn->forward(conv->forward(x))); }
  std::vector<at::Tensor> params() const {
    std::vector<at::Tensor> p = conv->parameters();
    for (const at::Tensor& t : bn->parameters()) p.push_back(t);
    return p;
  }
  void CopyFrom(const Block& o) {
    torch::NoGradGuard g;
    for (size_t i = 0; i < params().size(); ++i) params()[i].copy_(o.params()[i]);
  }
};

std::vector<at::Tensor> RunBlock(const Block& b, const at::Tensor& x, bool recompute) {
  if (!recompute) return {b(x)};
  Block copy = b;  // shares the modules
  return Recompute([copy](const std::vector<at::Tensor>& in) { return std::vector<at::Tensor>{copy(in[0])}; },
                   {x}, b.params(), b.bn->buffers());
}

TEST(RecomputeTest, SameValuesGradientsAndRunningStatistics) {
  Block plain, rec;
  rec.CopyFrom(plain);
  const at::Tensor x0 = Randn({2, 3, 8, 6}, 1);
  const at::Tensor w = Randn({2, 4, 8, 6}, 2);  // fixed weighting of the output
  at::Tensor xa = x0.clone().requires_grad_(true), xb = x0.clone().requires_grad_(true);
  at::Tensor ya = RunBlock(plain, xa, false)[0], yb = RunBlock(rec, xb, true)[0];
  EXPECT_LE(MaxAbsDiff(ya, yb), 1e-6);
  // The recomputed region's output belongs to the graph through one node, not the region's.
  ASSERT_TRUE(yb.requires_grad());
  (ya * w).sum().backward();
  (yb * w).sum().backward();
  ASSERT_TRUE(xb.grad().defined());
  EXPECT_LE(MaxAbsDiff(xa.grad(), xb.grad()), 1e-5);
  const auto pa = plain.params(), pb = rec.params();
  for (size_t i = 0; i < pa.size(); ++i) {
    ASSERT_TRUE(pb[i].grad().defined()) << "parameter " << i;
    EXPECT_LE(MaxAbsDiff(pa[i].grad(), pb[i].grad()), 1e-5) << "parameter " << i;
    EXPECT_GT(pb[i].grad().abs().max().item<double>(), 0) << "parameter " << i;
  }
  // Running statistics moved once (by the forward), not twice (forward and rerun).
  EXPECT_LE(MaxAbsDiff(plain.bn->running_mean, rec.bn->running_mean), 1e-7);
  EXPECT_LE(MaxAbsDiff(plain.bn->running_var, rec.bn->running_var), 1e-7);
  EXPECT_EQ(plain.bn->num_batches_tracked.item<int64_t>(),
            rec.bn->num_batches_tracked.item<int64_t>());
  EXPECT_GT(rec.bn->running_mean.abs().max().item<double>(), 0);
}

TEST(RecomputeTest, ParametersGetGradientsWhenInputsDoNot) {
  // The pitfall of recomputation by a nested backward: with no input requiring a gradient
  // the region would drop out of the graph and its parameters would get none.
  Block plain, rec;
  rec.CopyFrom(plain);
  const at::Tensor x = Randn({1, 3, 5, 5}, 3);
  RunBlock(plain, x, false)[0].pow(2).sum().backward();
  RunBlock(rec, x, true)[0].pow(2).sum().backward();
  const auto pa = plain.params(), pb = rec.params();
  for (size_t i = 0; i < pa.size(); ++i) {
    ASSERT_TRUE(pb[i].grad().defined()) << "parameter " << i;
    EXPECT_LE(MaxAbsDiff(pa[i].grad(), pb[i].grad()), 1e-5) << "parameter " << i;
  }
}

TEST(RecomputeTest, FrozenParametersStillPassInputGradients) {
  Block b;
  for (at::Tensor& p : b.params()) p.requires_grad_(false);
  const at::Tensor x0 = Randn({1, 3, 4, 4}, 4);
  at::Tensor xa = x0.clone().requires_grad_(true), xb = x0.clone().requires_grad_(true);
  RunBlock(b, xa, false)[0].sum().backward();
  RunBlock(b, xb, true)[0].sum().backward();
  EXPECT_LE(MaxAbsDiff(xa.grad(), xb.grad()), 1e-5);
  EXPECT_FALSE(b.params()[0].grad().defined());
}

TEST(RecomputeTest, WithoutGradientsItIsAPlainCall) {
  Block b;
  torch::NoGradGuard no_grad;
  int calls = 0;
  Block copy = b;
  std::vector<at::Tensor> y = Recompute(
      [copy, &calls](const std::vector<at::Tensor>& in) {
        ++calls;
        return std::vector<at::Tensor>{copy(in[0])};
      },
      {Randn({1, 3, 4, 4}, 5)}, b.params(), b.bn->buffers());
  EXPECT_EQ(calls, 1);
  EXPECT_FALSE(y[0].requires_grad());
}

TEST(RecomputeTest, RerunsOnceInBackward) {
  Block b;
  int calls = 0;
  Block copy = b;
  at::Tensor x = Randn({1, 3, 4, 4}, 6).requires_grad_(true);
  std::vector<at::Tensor> y = Recompute(
      [copy, &calls](const std::vector<at::Tensor>& in) {
        ++calls;
        return std::vector<at::Tensor>{copy(in[0])};
      },
      {x}, b.params(), b.bn->buffers());
  EXPECT_EQ(calls, 1);
  y[0].sum().backward();
  EXPECT_EQ(calls, 2);
}

// FeatNet with every recomputation on against a copy of the same weights without: the same
// outputs and the same gradients of a loss over every head, at 32 x 32; with batch-norm
// decoders, also the same running statistics (a recomputed forward must not update them twice).
class RecomputeFeatNetTest : public ::testing::TestWithParam<DecoderNorm> {};

TEST_P(RecomputeFeatNetTest, MatchesTheUnrecomputedNetwork) {
  at::manual_seed(7);
  FeatNetOptions options;
  options.decoder_norm = GetParam();
  FeatNet plain(options);
  FeatNet rec(options);
  {
    torch::NoGradGuard g;
    auto a = plain->parameters(), b = rec->parameters();
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) b[i].copy_(a[i]);
  }
  rec->set_recompute(/*decoders=*/true, /*encoder=*/true);
  plain->train();
  rec->train();
  const at::Tensor x0 = testing::Rand({2, 3, 32, 32}, 8);
  auto loss = [](const FeatNetOutput& o) {
    return o.detector.pow(2).mean() + o.scores.mean() + o.descriptors.pow(2).mean() * 0.1 +
           o.keypoint_descriptors.sum(-1).pow(2).mean() * 1e-3 + o.keypoints.mean() * 1e-2 +
           o.keypoint_scores.mean();
  };
  at::Tensor xa = x0.clone().requires_grad_(true), xb = x0.clone().requires_grad_(true);
  FeatNetOutput oa = plain->forward(xa), ob = rec->forward(xb);
  EXPECT_LE(MaxAbsDiff(oa.detector, ob.detector), 1e-5);
  EXPECT_LE(MaxAbsDiff(oa.scores, ob.scores), 1e-6);
  EXPECT_LE(MaxAbsDiff(oa.descriptors, ob.descriptors), 1e-5);
  EXPECT_LE(MaxAbsDiff(oa.keypoints, ob.keypoints), 1e-4);
  loss(oa).backward();
  loss(ob).backward();
  EXPECT_LE(MaxAbsDiff(xa.grad(), xb.grad()), 1e-5 * (1 + xa.grad().abs().max().item<double>()));
  auto na = plain->named_parameters(), nb = rec->named_parameters();
  int compared = 0;
  for (const auto& item : na) {
    const at::Tensor& ga = item.value().grad();
    const at::Tensor& gb = nb[item.key()].grad();
    ASSERT_TRUE(gb.defined()) << item.key();
    const double scale = 1 + ga.abs().max().item<double>();
    EXPECT_LE(MaxAbsDiff(ga, gb), 1e-4 * scale) << item.key();
    ++compared;
  }
  EXPECT_GT(compared, 40);
  auto ba = plain->named_buffers(), bb = rec->named_buffers();
  for (const auto& item : ba) {
    EXPECT_LE(MaxAbsDiff(item.value().to(at::kDouble), bb[item.key()].to(at::kDouble)), 1e-6)
        << item.key();
  }
  if (GetParam() == DecoderNorm::kBatch) {
    EXPECT_GT(ba.size(), 20u);
  }
}

INSTANTIATE_TEST_SUITE_P(DecoderNorms, RecomputeFeatNetTest,
                         ::testing::Values(DecoderNorm::kInstance, DecoderNorm::kBatch),
                         [](const ::testing::TestParamInfo<DecoderNorm>& p) {
                           return std::string(DecoderNormName(p.param));
                         });

}  // namespace
}  // namespace noctua
