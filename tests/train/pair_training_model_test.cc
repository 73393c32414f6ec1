#include "core/train/pair_training_model.h"

#include <string>

#include <gtest/gtest.h>

namespace noctua {
namespace {

TEST(PairTrainingModelOptionsTest, ReadsEveryKeyAndKeepsWhatTheTextLeavesOut) {
  PairTrainingModelOptions o;
  o.data_dir = "/data/world";
  o.manifest = "/data/world/other.txt";
  ASSERT_TRUE(ParsePairTrainingModelOptions(
                  R"({"pretrained_featnet": "/ck/featnet.ckpt", "stage": 1,
                      "init_checkpoint": "/ck/stage0.ckpt"})",
                  &o)
                  .ok());
  EXPECT_EQ(o.pretrained_featnet, "/ck/featnet.ckpt");
  EXPECT_EQ(o.init_checkpoint, "/ck/stage0.ckpt");
  EXPECT_EQ(o.stage, 1);
  EXPECT_EQ(o.manifest, "/data/world/other.txt");  // absent: unchanged
  EXPECT_EQ(o.data_dir, "/data/world");            // not a model option
  EXPECT_TRUE(ParsePairTrainingModelOptions("", &o).ok());
  EXPECT_EQ(o.stage, 1);
}

TEST(PairTrainingModelOptionsTest, BadTextNamesTheFieldAndChangesNothing) {
  PairTrainingModelOptions o;
  o.stage = 1;
  o.manifest = "m.txt";
  for (const char* text : {R"({"stage": "one"})", R"({"stgae": 1})", R"({"manifest": 3})",
                           R"([1, 2])", "{not json", R"({"stage": 1.5})"}) {
    SCOPED_TRACE(text);
    const Status s = ParsePairTrainingModelOptions(text, &o);
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find("model_options"), std::string::npos) << s;
    EXPECT_EQ(o.stage, 1);
    EXPECT_EQ(o.manifest, "m.txt");
  }
  const Status unknown = ParsePairTrainingModelOptions(R"({"stgae": 1})", &o);
  EXPECT_NE(unknown.message().find("stgae"), std::string::npos) << unknown;
  const Status type = ParsePairTrainingModelOptions(R"({"stage": "one"})", &o);
  EXPECT_NE(type.message().find("stage"), std::string::npos) << type;
}

}  // namespace
}  // namespace noctua
