#include "core/models/model_options.h"

#include <gtest/gtest.h>

#include "core/config/config.h"

namespace noctua {
namespace {

TEST(ModelOptionsTest, DefaultsAreValidAndParse) {
  ModelOptions o;
  ASSERT_TRUE(o.Validate().ok());
  EXPECT_EQ(o.TransNetOutputMode(), TransNetOutput::kSigmoid);
  EXPECT_EQ(o.FeatNetScore(), ScoreActivation::kSigmoid);
  EXPECT_EQ(o.Reduction(), LossReduction::kMean);
  EXPECT_EQ(o.Outliers(), OutlierCheck::kStereo);
  EXPECT_EQ(o.KeypointError(), KeypointLoss::kReprojection);
  EXPECT_EQ(o.KeypointMatches(), KeypointSupervision::kVisible);
  EXPECT_EQ(o.Descriptors(), DescriptorNorm::kImage);
  EXPECT_EQ(o.DecoderNormalisation(), DecoderNorm::kInstance);
  EXPECT_EQ(o.style_power, 1);
  EXPECT_TRUE(o.vgg.weights.empty());
}

TEST(ModelOptionsTest, BadValuesNameTheField) {
  ModelOptions o;
  o.transnet_output = "tanh";
  Status s = o.Validate();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("models.transnet_output"), std::string::npos);
  o = ModelOptions();
  o.style_power = 3;
  EXPECT_NE(o.Validate().message().find("models.style_power"), std::string::npos);
  o = ModelOptions();
  o.outlier_check = "4d";
  EXPECT_FALSE(o.Validate().ok());
  o = ModelOptions();
  o.matcher_chunk_pixels = -1;
  EXPECT_FALSE(o.Validate().ok());
  for (auto [field, value] : {std::pair<std::string, std::string>{"keypoint_loss", "2d"},
                              {"keypoint_supervision", "all"},
                              {"descriptor_norm", "l2"},
                              {"decoder_norm", "layer"}}) {
    o = ModelOptions();
    if (field == "keypoint_loss") o.keypoint_loss = value;
    if (field == "keypoint_supervision") o.keypoint_supervision = value;
    if (field == "descriptor_norm") o.descriptor_norm = value;
    if (field == "decoder_norm") o.decoder_norm = value;
    Status bad = o.Validate();
    EXPECT_NE(bad.message().find("models." + field), std::string::npos) << bad;
  }
}

TEST(ModelOptionsTest, ConfigTreeHoldsTheModelsSection) {
  StatusOr<NoctuaConfig> c = ParseConfig(
      R"({"models": {"style_power": 2, "outlier_check": "3d", "vgg": {"fallback_seed": 7}}})",
      "test");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->models.style_power, 2);
  EXPECT_EQ(c->models.Outliers(), OutlierCheck::k3d);
  EXPECT_EQ(c->models.vgg.fallback_seed, 7);
  StatusOr<NoctuaConfig> bad = ParseConfig(R"({"models": {"loss_reduction": "max"}})", "test");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("models.loss_reduction"), std::string::npos);
}

}  // namespace
}  // namespace noctua
