#include "core/models/vgg16.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <gtest/gtest.h>

#include "core/models/featnet.h"
#include "core/models/perceptual_loss.h"
#include "core/models/tensor_file.h"
#include "tests/models/test_util.h"

namespace noctua {
namespace {

TEST(Vgg16Test, ParameterNamesAndShapesAreTorchvisions) {
  Vgg16Features net(5);
  auto params = net->named_parameters();
  EXPECT_EQ(params.size(), 26u);
  ASSERT_TRUE(params.contains("0.weight"));
  EXPECT_TRUE(params["0.weight"].sizes().equals({64, 3, 3, 3}));
  ASSERT_TRUE(params.contains("28.bias"));
  EXPECT_TRUE(params["21.weight"].sizes().equals({512, 512, 3, 3}));
  EXPECT_TRUE(params["10.weight"].sizes().equals({256, 128, 3, 3}));
  EXPECT_EQ(Vgg16Features(4)->named_parameters().size(), 20u);
  FeatNet f;
  EXPECT_TRUE(f->named_parameters().contains("encoder.features.28.weight"));
  LossNetwork l;
  EXPECT_TRUE(l->named_parameters().contains("features.21.weight"));
  EXPECT_FALSE(l->named_parameters().contains("features.24.weight"));
}

TEST(Vgg16Test, TapShapesFollowTheBlocks) {
  c10::NoGradGuard no_grad;
  Vgg16Features net(5);
  Vgg16Taps t = net->forward(testing::Rand({2, 3, 48, 64}, 1));
  EXPECT_TRUE(t.relu1_2.sizes().equals({2, 64, 48, 64}));
  EXPECT_TRUE(t.relu2_2.sizes().equals({2, 128, 24, 32}));
  EXPECT_TRUE(t.relu3_3.sizes().equals({2, 256, 12, 16}));
  EXPECT_TRUE(t.relu4_3.sizes().equals({2, 512, 6, 8}));
  EXPECT_TRUE(t.relu5_3.sizes().equals({2, 512, 3, 4}));
  EXPECT_FALSE(Vgg16Features(4)->forward(testing::Rand({1, 3, 16, 16}, 2)).relu5_3.defined());
}

// Exports a torchvision VGG16 with random weights through tools/convert_vgg16.py (Debian's
// python3-torchvision), loads it into the FeatNet encoder and the loss network, and compares
// every tap with torchvision's own outputs on the same input.
TEST(Vgg16Test, ImportFromTorchvisionIsExact) {
  const std::string dir = ::testing::TempDir();
  const std::string weights = dir + "/vgg16_random.ntf";
  const std::string ref = dir + "/vgg16_reference.ntf";
  const std::string cmd = std::string("/usr/bin/python3 ") + NOCTUA_SOURCE_DIR +
                          "/tools/convert_vgg16.py --random-seed 5 --out " + weights +
                          " --reference " + ref + " --reference-seed 9 --reference-size 64x48";
  ASSERT_EQ(std::system(cmd.c_str()), 0)
      << "convert_vgg16.py failed: needs /usr/bin/python3 with python3-torchvision "
         "(tools/install-deps.sh)";
  Vgg16Options options;
  options.weights = weights;
  StatusOr<ResolvedVgg16Weights> resolved = ResolveVgg16Weights(options);
  ASSERT_TRUE(resolved.ok()) << resolved.status();
  EXPECT_TRUE(resolved->info.from_file);
  StatusOr<NamedTensors> r = ReadTensorFile(ref);
  ASSERT_TRUE(r.ok()) << r.status();
  const at::Tensor* input = FindTensor(*r, "input");
  ASSERT_NE(input, nullptr);

  StatusOr<FeatNet> featnet = MakeFeatNet(*resolved, FeatNetOptions{}, 0);
  ASSERT_TRUE(featnet.ok()) << featnet.status();
  StatusOr<LossNetwork> loss = MakeLossNetwork(*resolved);
  ASSERT_TRUE(loss.ok()) << loss.status();
  c10::NoGradGuard no_grad;
  Vgg16Taps enc = (*featnet)->encoder().forward(*input);
  Vgg16Taps lossf = (*loss)->forward(*input);
  const std::pair<const char*, const at::Tensor*> raw[] = {
      {"raw.relu1_2", &enc.relu1_2}, {"raw.relu2_2", &enc.relu2_2}, {"raw.relu3_3", &enc.relu3_3},
      {"raw.relu4_3", &enc.relu4_3}, {"raw.relu5_3", &enc.relu5_3},
      {"imagenet.relu1_2", &lossf.relu1_2}, {"imagenet.relu2_2", &lossf.relu2_2},
      {"imagenet.relu3_3", &lossf.relu3_3}, {"imagenet.relu4_3", &lossf.relu4_3}};
  for (const auto& [name, mine] : raw) {
    const at::Tensor* theirs = FindTensor(*r, name);
    ASSERT_NE(theirs, nullptr) << name;
    ASSERT_TRUE(mine->sizes().equals(theirs->sizes())) << name;
    const double scale = theirs->abs().max().item<double>();
    const double diff = testing::MaxAbsDiff(*mine, *theirs);
    EXPECT_GT(scale, 1e-3) << name << ": reference features are degenerate";
    EXPECT_LE(diff, 1e-5) << name << " (max |feature| " << scale << ")";
    std::printf("  %-17s max |torchvision - noctua| = %.3g (max |feature| %.3g)\n", name, diff,
                scale);
  }
}

TEST(Vgg16Test, MissingOrWrongTensorsAreNamed) {
  Vgg16Features net(4);
  NamedTensors w;
  for (int idx : net->conv_indices()) {
    w.emplace_back("features." + std::to_string(idx) + ".weight", net->conv(idx)->weight.detach());
    w.emplace_back("features." + std::to_string(idx) + ".bias", net->conv(idx)->bias.detach());
  }
  EXPECT_TRUE(CopyVgg16Weights(w, net.get()).ok());
  Vgg16Features full(5);
  Status s = CopyVgg16Weights(w, full.get());  // blocks 1-4 only: conv 24 is missing
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("features.24.weight"), std::string::npos);
  w[0].second = at::zeros({64, 3, 5, 5});
  const at::Tensor before = net->conv(0)->weight.detach().clone();
  s = CopyVgg16Weights(w, net.get());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("features.0.weight"), std::string::npos);
  EXPECT_TRUE(net->conv(0)->weight.equal(before));  // unchanged on error
  Vgg16Options o;
  o.weights = ::testing::TempDir() + "/no_such_vgg.ntf";
  EXPECT_EQ(ResolveVgg16Weights(o).status().code(), StatusCode::kNotFound);
}

TEST(Vgg16Test, FallbackIsSeededAndScaledByFanIn) {
  StatusOr<ResolvedVgg16Weights> r = ResolveVgg16Weights(Vgg16Options{});  // warns once
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->info.from_file);
  EXPECT_EQ(r->info.Describe(), "random fallback (seed 16)");
  StatusOr<LossNetwork> a = MakeLossNetwork(*r);
  StatusOr<LossNetwork> b = MakeLossNetwork(*r);
  ASSERT_TRUE(a.ok() && b.ok());
  for (int idx : (*a)->vgg().conv_indices()) {
    EXPECT_TRUE((*a)->vgg().conv(idx)->weight.equal((*b)->vgg().conv(idx)->weight)) << idx;
    EXPECT_FALSE((*a)->vgg().conv(idx)->weight.requires_grad());
  }
  ResolvedVgg16Weights other = *r;
  other.info.fallback_seed = 17;
  StatusOr<LossNetwork> c = MakeLossNetwork(other);
  ASSERT_TRUE(c.ok());
  EXPECT_FALSE((*a)->vgg().conv(2)->weight.equal((*c)->vgg().conv(2)->weight));
  // Kaiming fan_in: std sqrt(2 / (C_in 9)); conv 12 has 589,824 weights.
  const at::Tensor w = (*a)->vgg().conv(12)->weight;
  EXPECT_NEAR(w.std().item<double>(), std::sqrt(2.0 / (256 * 9)), 5e-3 * std::sqrt(2.0 / 2304));
  EXPECT_NEAR(w.mean().item<double>(), 0.0, 1e-3 * std::sqrt(2.0 / 2304) * 10);
  EXPECT_EQ((*a)->vgg().conv(12)->bias.abs().max().item<double>(), 0.0);
}

}  // namespace
}  // namespace noctua
