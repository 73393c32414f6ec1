#include "core/models/featnet.h"

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <gtest/gtest.h>

#include "core/models/feature_ops.h"
#include "tests/models/test_util.h"

namespace noctua {
namespace {

TEST(FeatNetTest, ShapesRangesAndOneKeypointPerCellInsideItsCell) {
  c10::NoGradGuard g;
  FeatNet net;
  net->eval();
  at::Tensor x = testing::Rand({2, 3, 48, 64}, 1);
  FeatNetOutput o = net->forward(x);
  EXPECT_TRUE(o.detector.sizes().equals({2, 1, 48, 64}));
  EXPECT_TRUE(o.scores.sizes().equals({2, 1, 48, 64}));
  EXPECT_TRUE(o.descriptors.sizes().equals({2, 960, 48, 64}));
  ASSERT_TRUE(o.keypoints.sizes().equals({2, 12, 2}));
  EXPECT_TRUE(o.keypoint_descriptors.sizes().equals({2, 12, 960}));
  EXPECT_TRUE(o.keypoint_scores.sizes().equals({2, 12}));
  EXPECT_GE(o.scores.min().item<double>(), 0.0);
  EXPECT_LE(o.scores.max().item<double>(), 1.0);
  EXPECT_GE(o.keypoint_scores.min().item<double>(), 0.0);
  EXPECT_LE(o.keypoint_scores.max().item<double>(), 1.0);
  auto k = o.keypoints.accessor<float, 3>();
  for (int b = 0; b < 2; ++b) {
    for (int n = 0; n < 12; ++n) {
      const int cx = n % 4, cy = n / 4;
      EXPECT_GE(k[b][n][0], 16 * cx);
      EXPECT_LE(k[b][n][0], 16 * cx + 15);
      EXPECT_GE(k[b][n][1], 16 * cy);
      EXPECT_LE(k[b][n][1], 16 * cy + 15);
    }
  }
  // Each keypoint descriptor: zero mean, unit std over the 960 channels.
  EXPECT_LE(o.keypoint_descriptors.mean(-1).abs().max().item<double>(), 1e-4);
  EXPECT_LE((o.keypoint_descriptors.pow(2).mean(-1) - 1).abs().max().item<double>(), 1e-3);
}

TEST(FeatNetTest, DescriptorsAreTheResizedEncoderTapsInOrder) {
  c10::NoGradGuard g;
  FeatNet net(FeatNetOptions{ScoreActivation::kSigmoid, DescriptorNorm::kNone});
  at::Tensor x = testing::Rand({1, 3, 32, 48}, 2);
  FeatNetOutput o = net->forward(x);
  Vgg16Taps e = net->encoder().forward(x);
  EXPECT_TRUE(o.descriptors.narrow(1, 0, 64).equal(e.relu1_2));
  at::Tensor e2 = at::upsample_bilinear2d(e.relu2_2, {32, 48}, false);
  at::Tensor e4 = at::upsample_bilinear2d(e.relu4_3, {32, 48}, false);
  EXPECT_LE(testing::MaxAbsDiff(o.descriptors.narrow(1, 64, 128), e2), 1e-6);
  EXPECT_LE(testing::MaxAbsDiff(o.descriptors.narrow(1, 448, 512), e4), 1e-6);
  // Keypoint descriptors are the dense map sampled at the keypoints, then normalised.
  at::Tensor sampled = SampleBilinear(o.descriptors, o.keypoints);
  at::Tensor m = sampled.mean(-1, true);
  at::Tensor sd = (sampled - m).pow(2).mean(-1, true).sqrt();
  EXPECT_LE(testing::MaxAbsDiff(o.keypoint_descriptors, (sampled - m) / sd), 1e-4);
  EXPECT_LE(testing::MaxAbsDiff(o.keypoint_scores, SampleBilinear(o.scores, o.keypoints).squeeze(-1)),
            1e-6);
}

// kImage (the default): each channel of the dense map standardised over the image's pixels,
// per image of the batch; computed here from the taps of the same network without it.
TEST(FeatNetTest, ImageDescriptorNormStandardisesEachChannelOverEachImage) {
  c10::NoGradGuard g;
  at::manual_seed(3);  // the same initial weights for both
  FeatNet plain(FeatNetOptions{ScoreActivation::kSigmoid, DescriptorNorm::kNone});
  at::manual_seed(3);
  FeatNet normed(FeatNetOptions{ScoreActivation::kSigmoid, DescriptorNorm::kImage});
  at::Tensor x = testing::Rand({2, 3, 32, 48}, 4);
  x[1].mul_(0.1);  // a dark second image: its statistics must not leak into the first's
  const at::Tensor raw = plain->forward(x).descriptors.to(at::kDouble);
  const at::Tensor d = normed->forward(x).descriptors.to(at::kDouble);
  for (int64_t i = 0; i < 2; ++i) {
    at::Tensor r = raw[i].reshape({960, -1});
    at::Tensor c = r - r.mean(1, true);
    at::Tensor expect = c / (c.pow(2).mean(1, true) + 1e-10).sqrt();
    EXPECT_LE((d[i].reshape({960, -1}) - expect).abs().max().item<double>(), 1e-4) << i;
  }
  EXPECT_LE(d.mean({2, 3}).abs().max().item<double>(), 1e-5);
}

TEST(FeatNetTest, ImageSoftmaxScoresPeakAtOne) {
  c10::NoGradGuard g;
  FeatNet net(FeatNetOptions{ScoreActivation::kImageSoftmax});
  FeatNetOutput o = net->forward(testing::Rand({2, 3, 32, 32}, 3));
  for (int b = 0; b < 2; ++b) {
    EXPECT_NEAR(o.scores[b].max().item<double>(), 1.0, 1e-6);
    EXPECT_GE(o.scores[b].min().item<double>(), 0.0);
  }
}

TEST(FeatNetTest, GradientsAreFiniteEverywhere) {
  FeatNet net;
  net->train();
  at::Tensor x = testing::Rand({2, 3, 32, 32}, 4);
  FeatNetOutput o = net->forward(x);
  at::Tensor loss = o.keypoints.sum() * 1e-2 + o.keypoint_descriptors.pow(3).mean() +
                    o.keypoint_scores.sum() + o.descriptors.mean();
  loss.backward();
  int with_grad = 0;
  for (const auto& p : net->named_parameters()) {
    if (!p.value().grad().defined()) continue;
    ++with_grad;
    EXPECT_TRUE(testing::AllFinite(p.value().grad())) << p.key();
  }
  EXPECT_EQ(with_grad, static_cast<int>(net->parameters().size()));
}

TEST(FeatNetTest, FallbackEncoderIsTorchvisionsInitialisationFromASeed) {
  StatusOr<ResolvedVgg16Weights> w = ResolveVgg16Weights(Vgg16Options{});
  ASSERT_TRUE(w.ok());
  StatusOr<FeatNet> a = MakeFeatNet(*w, FeatNetOptions{}, 3);
  StatusOr<FeatNet> b = MakeFeatNet(*w, FeatNetOptions{}, 3);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE((*a)->encoder().conv(26)->weight.equal((*b)->encoder().conv(26)->weight));
  // fan_out: std sqrt(2 / (C_out 9)) for conv 5 (64 -> 128).
  EXPECT_NEAR((*a)->encoder().conv(5)->weight.std().item<double>(), std::sqrt(2.0 / (128 * 9)),
              0.02 * std::sqrt(2.0 / (128 * 9)));
}

}  // namespace
}  // namespace noctua
