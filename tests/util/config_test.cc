#include "core/config/config.h"

#include <unistd.h>

#include <gtest/gtest.h>

#include "core/util/files.h"
#include "core/util/json_fields.h"

namespace noctua {
namespace {

TEST(ConfigTest, DefaultsAreThePapersValues) {
  const NoctuaConfig c;
  ASSERT_TRUE(c.Validate().ok());
  // what-to-learn.tex, Training and Inference.
  EXPECT_EQ(c.train.weights.style, 1e-5);
  EXPECT_EQ(c.train.weights.content, 1e-5);
  EXPECT_EQ(c.train.weights.pose, 10.0);
  EXPECT_EQ(c.train.weights.keypoint, 2.0);
  EXPECT_EQ(c.train.learning_rate, 1e-5);
  EXPECT_EQ(c.train.epochs, 100);
  // docs/data.md, calibration.json; docs/conventions.md, Cameras and images (depth range);
  // docs/geometry.md, RANSAC (public defaults).
  EXPECT_EQ(c.camera.calibration.fu, 387.777);
  EXPECT_EQ(c.camera.calibration.cu, 257.446);
  EXPECT_EQ(c.camera.calibration.baseline, 0.239965);
  EXPECT_EQ(c.camera.min_depth, 0.1);
  EXPECT_EQ(c.camera.max_depth, 400.0);
  EXPECT_EQ(c.ransac.iterations, 15);
  EXPECT_EQ(c.ransac.sample_size, 6);
  EXPECT_EQ(c.ransac.inlier_threshold, 4.0);
  EXPECT_EQ(c.ransac.early_exit_ratio, 0.6);
  EXPECT_EQ(c.train.match_temperature, 30.0);
}

TEST(ConfigTest, ParsesAndValidatesNamingTheField) {
  StatusOr<NoctuaConfig> ok =
      ParseConfig(R"({"camera": {"calibration": {"fu": 200, "fv": 200}}, "ransac": {"iterations": 50}})",
                  "c.json");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->camera.calibration.fu, 200);
  EXPECT_EQ(ok->ransac.iterations, 50);

  struct Case {
    const char* json;
    const char* expect;  // substring of the message
  };
  const Case cases[] = {
      {R"({"camera": {"calibration": {"fu": -1}}})", "calibration.fu: must be finite and > 0"},
      {R"({"camera": {"calibration": {"baseline": 0}}})", "calibration.baseline"},
      {R"({"camera": {"T_sv": [1, 0, 0]}})", "camera.T_sv: expected 16 numbers"},
      {R"({"camera": {"T_sv": [2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}})", "camera.T_sv"},
      {R"({"camera": {"max_depth": 0.05}})", "camera.max_depth"},
      {R"({"ransac": {"iterations": 0}})", "ransac.iterations: must be >= 1"},
      {R"({"ransac": {"iterations": "many"}})", "ransac.iterations: expected an integer"},
      {R"({"train": {"learning_rate": -1}})", "train.learning_rate"},
      {R"({"train": {"weights": {"pose": -2}}})", "train.weights.pose"},
      {R"({"trian": {}})", "trian: unknown field"},
      {R"({"inference": {"match_weights": "scores2"}})",
       "inference.match_weights: must be scores, zncc or uniform"},
      {R"({"camera": {"calibration": {"fu": null}}})", "camera.calibration.fu: expected a number, got null"},
      {R"({"data": {"loader": {"read_ahead": "yes"}}})",
       "data.loader.read_ahead: 'yes' is not auto, on or off"},
      {R"({"features": {"dense_surf": {"reference": "day"}}})",
       "dense_surf.reference: 'day' is not target or source"},
  };
  for (const Case& c : cases) {
    StatusOr<NoctuaConfig> r = ParseConfig(c.json, "c.json");
    ASSERT_FALSE(r.ok()) << c.json;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos)
        << c.json << " -> " << r.status();
    EXPECT_NE(r.status().message().find("c.json"), std::string::npos) << r.status();
  }
}

TEST(ConfigTest, LoadConfigFileThenOverrides) {
  const std::string path = ::testing::TempDir() + "/noctua_cfg_" + std::to_string(::getpid());
  ASSERT_TRUE(WriteFileAtomic(path, R"({"ransac": {"iterations": 30, "seed": 5}})").ok());
  StatusOr<NoctuaConfig> c = LoadConfig(path, {"ransac.iterations=40", "train.epochs=3"});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->ransac.iterations, 40);
  EXPECT_EQ(c->ransac.seed, 5);
  EXPECT_EQ(c->train.epochs, 3);
  EXPECT_FALSE(LoadConfig(path, {"ransac.iterations=0"}).ok());
  EXPECT_EQ(LoadConfig("/nonexistent.json").status().code(), StatusCode::kNotFound);
  // The printed config reads back to the same values.
  StatusOr<NoctuaConfig> again = ParseConfig(WriteJsonFields(*c), "dump");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(WriteJsonFields(*again), WriteJsonFields(*c));
}

}  // namespace
}  // namespace noctua
