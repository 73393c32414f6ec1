#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "core/config/config.h"
#include "core/data/image_codec.h"
#include "core/data/manifest.h"
#include "core/data/utias_layout.h"
#include "core/localize/localizer.h"
#include "core/models/lightglue.h"
#include "tests/support/stereo_frames.h"
#include "tests/support/tiny_dataset.h"

namespace noctua {
namespace {

using testing::StereoFrameAt;

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// A short rendered route at 256 x 192 (the public disparity range), its repeats at `hour`.
testing::TinyDatasetOptions World(double hour) {
  testing::TinyDatasetOptions o;
  o.width = 256;
  o.height = 192;
  o.runs = 3;
  o.frames = 10;
  o.train_pairs = 2;
  o.test_pairs = 6;
  o.seed = 5;
  o.first_repeat_hour = hour;
  o.num_disparities = 48;
  return o;
}

struct Tally {
  int pairs = 0, localized = 0, within = 0;  // within 0.25 m and 2 degrees of the truth
};

Tally Evaluate(const std::string& method, const testing::TinyDataset& tiny) {
  UtiasDataset dataset = *ReadUtiasDataset(tiny.root);
  Manifest manifest = *ReadManifest(tiny.manifest);
  LocalizerSpec spec;
  spec.method = method;
  StatusOr<std::unique_ptr<Localizer>> loc = CreateLocalizer(spec, tiny.config);
  EXPECT_TRUE(loc.ok()) << loc.status();
  Tally t;
  if (!loc.ok()) return t;
  for (const Sample& s : manifest.test) {
    StatusOr<LocalizationResult> r = (*loc)->Localize(
        StereoFrameAt(dataset, s.source), StereoFrameAt(dataset, s.target), tiny.config.ransac);
    EXPECT_TRUE(r.ok()) << r.status();
    ++t.pairs;
    if (!r.ok() || !r->localized()) continue;
    ++t.localized;
    const SE3& T = r->T_target_source.se3();
    if (SE3::TranslationDistance(T, s.T_ts.se3()) < 0.25 &&
        SE3::RotationAngle(T, s.T_ts.se3()) < 2 * kDeg) {
      ++t.within;
    }
  }
  return t;
}

// XFeat's keypoints go through the same disparity sampling, back-projection and RANSAC as the
// classical rows: a wrong coordinate convention (x and y swapped, pixel corners for centres,
// the resize scale) or a descriptor mismatch between the two frames leaves every pair far
// from the truth.
TEST(XFeatLocalizerTest, LocalizesRenderedDayAndNightPairs) {
  for (const double hour : {12.5, 22.0}) {
    SCOPED_TRACE(hour);
    const testing::TinyDataset& tiny = GetTinyDataset(World(hour));
    const Tally xfeat = Evaluate("xfeat", tiny);
    const Tally glue = Evaluate("xfeat-lighterglue", tiny);
    const Tally sift = Evaluate("sift", tiny);
    std::printf("repeats at %.1f h: xfeat %d / %d within 0.25 m and 2 deg (%d localized); "
                "xfeat-lighterglue %d / %d (%d); sift %d / %d (%d)\n",
                hour, xfeat.within, xfeat.pairs, xfeat.localized, glue.within, glue.pairs,
                glue.localized, sift.within, sift.pairs, sift.localized);
    // Measured (2026-12-21): day xfeat 4 of 6, sift 4 of 6; night xfeat 4 of 6, sift 0 of 6.
    ASSERT_GT(xfeat.pairs, 0);
    EXPECT_GE(2 * xfeat.within, xfeat.pairs);
    EXPECT_GE(2 * glue.within, glue.pairs);
    if (hour > 20) {
      EXPECT_GT(xfeat.within, sift.within);
    }
  }
}

TEST(XFeatLocalizerTest, NamesItsWeightsAndRefusesOthersFrames) {
  const testing::TinyDataset& tiny = GetTinyDataset(World(12.5));
  LocalizerSpec spec;
  spec.method = "xfeat";
  StatusOr<std::unique_ptr<Localizer>> a = CreateLocalizer(spec, tiny.config);
  StatusOr<std::unique_ptr<Localizer>> b = CreateLocalizer(spec, tiny.config);
  ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
  EXPECT_EQ((*a)->method(), "xfeat");
  EXPECT_EQ((*a)->model_version().rfind("xfeat@", 0), 0u) << (*a)->model_version();
  EXPECT_EQ((*a)->model_version().size(), 6u + 12u);
  UtiasDataset dataset = *ReadUtiasDataset(tiny.root);
  Manifest manifest = *ReadManifest(tiny.manifest);
  const Sample& s = manifest.test.at(0);
  auto src = (*a)->Prepare(StereoFrameAt(dataset, s.source), FrameRole::kSource);
  auto tgt = (*b)->Prepare(StereoFrameAt(dataset, s.target), FrameRole::kTarget);
  ASSERT_TRUE(src.ok() && tgt.ok());
  EXPECT_EQ((*a)->Match(**src, **tgt, tiny.config.ransac).status().code(),
            StatusCode::kInvalidArgument);

  NoctuaConfig config = tiny.config;
  config.features.xfeat.weights = ::testing::TempDir() + "/missing/xfeat.ntf";
  StatusOr<std::unique_ptr<Localizer>> missing = CreateLocalizer(spec, config);
  ASSERT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("tools/fetch_xfeat.sh"), std::string::npos);
  config.features.xfeat.top_k = 0;
  EXPECT_EQ(CreateLocalizer(spec, config).status().code(), StatusCode::kInvalidArgument);
}

TEST(XFeatLocalizerTest, TheLighterGlueRowNamesBothWeightFiles) {
  const testing::TinyDataset& tiny = GetTinyDataset(World(12.5));
  LocalizerSpec spec;
  spec.method = "xfeat-lighterglue";
  StatusOr<std::unique_ptr<Localizer>> a = CreateLocalizer(spec, tiny.config);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ((*a)->method(), "xfeat-lighterglue");
  // xfeat-lighterglue@<XFeat's digest>+<LighterGlue's>
  EXPECT_EQ((*a)->model_version().rfind("xfeat-lighterglue@", 0), 0u) << (*a)->model_version();
  EXPECT_EQ((*a)->model_version().size(), 18u + 12u + 1u + 12u) << (*a)->model_version();

  NoctuaConfig config = tiny.config;
  config.features.lighterglue.weights = ::testing::TempDir() + "/missing/glue.ntf";
  StatusOr<std::unique_ptr<Localizer>> missing = CreateLocalizer(spec, config);
  ASSERT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("tools/fetch_xfeat.sh"), std::string::npos);
  config.features.lighterglue.weights = "";
  config.features.lighterglue.filter_threshold = 1.0;
  EXPECT_EQ(CreateLocalizer(spec, config).status().code(), StatusCode::kInvalidArgument);
  // The plain row does not need LighterGlue's file.
  config = tiny.config;
  config.features.lighterglue.weights = ::testing::TempDir() + "/missing/glue.ntf";
  spec.method = "xfeat";
  EXPECT_TRUE(CreateLocalizer(spec, config).ok());
}

// DISK's keypoints (integer pixels, RGB input) go through the same stereo and RANSAC; its
// LightGlue matches them. Measured (2026-12-24): see the printout; the bound is the XFeat
// row's, half of the pairs by day and at night.
TEST(DiskLightGlueLocalizerTest, LocalizesRenderedDayAndNightPairs) {
  for (const double hour : {12.5, 22.0}) {
    SCOPED_TRACE(hour);
    const testing::TinyDataset& tiny = GetTinyDataset(World(hour));
    const Tally disk = Evaluate("disk-lightglue", tiny);
    const Tally sift = Evaluate("sift", tiny);
    std::printf("repeats at %.1f h: disk-lightglue %d / %d within 0.25 m and 2 deg (%d "
                "localized); sift %d / %d (%d)\n",
                hour, disk.within, disk.pairs, disk.localized, sift.within, sift.pairs,
                sift.localized);
    ASSERT_GT(disk.pairs, 0);
    EXPECT_GE(2 * disk.within, disk.pairs);
    if (hour > 20) {
      EXPECT_GT(disk.within, sift.within);
    }
  }
}

TEST(DiskLightGlueLocalizerTest, NamesBothWeightFilesAndRefusesBadOptions) {
  const testing::TinyDataset& tiny = GetTinyDataset(World(12.5));
  LocalizerSpec spec;
  spec.method = "disk-lightglue";
  StatusOr<std::unique_ptr<Localizer>> a = CreateLocalizer(spec, tiny.config);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ((*a)->method(), "disk-lightglue");
  // disk-lightglue@<DISK's digest>+<LightGlue's>
  EXPECT_EQ((*a)->model_version().rfind("disk-lightglue@", 0), 0u) << (*a)->model_version();
  EXPECT_EQ((*a)->model_version().size(), 15u + 12u + 1u + 12u) << (*a)->model_version();

  for (const bool glue : {false, true}) {
    NoctuaConfig config = tiny.config;
    (glue ? config.features.disk_lightglue.weights : config.features.disk.weights) =
        ::testing::TempDir() + "/missing/weights.ntf";
    StatusOr<std::unique_ptr<Localizer>> missing = CreateLocalizer(spec, config);
    ASSERT_EQ(missing.status().code(), StatusCode::kNotFound) << missing.status();
    EXPECT_NE(missing.status().message().find("tools/fetch_lightglue.sh"), std::string::npos)
        << missing.status();
  }
  NoctuaConfig config = tiny.config;
  // XFeat's LighterGlue reads 64-d descriptors, not DISK's 128.
  config.features.disk_lightglue.weights = DefaultLighterGlueWeightsPath();
  StatusOr<std::unique_ptr<Localizer>> wrong = CreateLocalizer(spec, config);
  ASSERT_EQ(wrong.status().code(), StatusCode::kInvalidArgument) << wrong.status();
  EXPECT_NE(wrong.status().message().find("128"), std::string::npos) << wrong.status();
  config = tiny.config;
  config.features.disk.nms_window = 4;
  EXPECT_EQ(CreateLocalizer(spec, config).status().code(), StatusCode::kInvalidArgument);
  config = tiny.config;
  config.features.disk_lightglue.filter_threshold = -0.5;
  EXPECT_EQ(CreateLocalizer(spec, config).status().code(), StatusCode::kInvalidArgument);
}

// ALIKED's keypoints are sub-pixel, like SIFT's: the stereo pipeline reads the disparity at the
// nearest pixel. Its LightGlue matches them. Measured (2026-12-24): see the printout; the
// bound is the DISK row's, half of the pairs by day and at night, and better than SIFT at
// night.
TEST(AlikedLightGlueLocalizerTest, LocalizesRenderedDayAndNightPairs) {
  for (const double hour : {12.5, 22.0}) {
    SCOPED_TRACE(hour);
    const testing::TinyDataset& tiny = GetTinyDataset(World(hour));
    const Tally aliked = Evaluate("aliked-lightglue", tiny);
    const Tally sift = Evaluate("sift", tiny);
    std::printf("repeats at %.1f h: aliked-lightglue %d / %d within 0.25 m and 2 deg (%d "
                "localized); sift %d / %d (%d)\n",
                hour, aliked.within, aliked.pairs, aliked.localized, sift.within, sift.pairs,
                sift.localized);
    ASSERT_GT(aliked.pairs, 0);
    EXPECT_GE(2 * aliked.within, aliked.pairs);
    if (hour > 20) {
      EXPECT_GT(aliked.within, sift.within);
    }
  }
}

TEST(AlikedLightGlueLocalizerTest, NamesBothWeightFilesAndRefusesBadOptions) {
  const testing::TinyDataset& tiny = GetTinyDataset(World(12.5));
  LocalizerSpec spec;
  spec.method = "aliked-lightglue";
  StatusOr<std::unique_ptr<Localizer>> a = CreateLocalizer(spec, tiny.config);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ((*a)->method(), "aliked-lightglue");
  // aliked-lightglue@<ALIKED's digest>+<LightGlue's>
  EXPECT_EQ((*a)->model_version().rfind("aliked-lightglue@", 0), 0u) << (*a)->model_version();
  EXPECT_EQ((*a)->model_version().size(), 17u + 12u + 1u + 12u) << (*a)->model_version();

  for (const bool glue : {false, true}) {
    NoctuaConfig config = tiny.config;
    (glue ? config.features.aliked_lightglue.weights : config.features.aliked.weights) =
        ::testing::TempDir() + "/missing/weights.ntf";
    StatusOr<std::unique_ptr<Localizer>> missing = CreateLocalizer(spec, config);
    ASSERT_EQ(missing.status().code(), StatusCode::kNotFound) << missing.status();
    EXPECT_NE(missing.status().message().find("tools/fetch_lightglue.sh"), std::string::npos)
        << missing.status();
  }
  NoctuaConfig config = tiny.config;
  // XFeat's LighterGlue reads 64-d descriptors, not ALIKED's 128.
  config.features.aliked_lightglue.weights = DefaultLighterGlueWeightsPath();
  StatusOr<std::unique_ptr<Localizer>> wrong = CreateLocalizer(spec, config);
  ASSERT_EQ(wrong.status().code(), StatusCode::kInvalidArgument) << wrong.status();
  EXPECT_NE(wrong.status().message().find("128"), std::string::npos) << wrong.status();
  struct Bad {
    const char* field;
    void (*set)(NoctuaConfig&);
  };
  for (const Bad& bad :
       {Bad{"aliked.nms_radius", [](NoctuaConfig& c) { c.features.aliked.nms_radius = 0; }},
        Bad{"aliked.detection_threshold",
            [](NoctuaConfig& c) { c.features.aliked.detection_threshold = 0; }},
        Bad{"aliked.max_keypoints", [](NoctuaConfig& c) { c.features.aliked.max_keypoints = 0; }},
        Bad{"aliked.min_long_side",
            [](NoctuaConfig& c) { c.features.aliked.min_long_side = -1; }},
        Bad{"aliked_lightglue.filter_threshold",
            [](NoctuaConfig& c) { c.features.aliked_lightglue.filter_threshold = -0.5; }}}) {
    config = tiny.config;
    bad.set(config);
    const Status status = CreateLocalizer(spec, config).status();
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument) << bad.field;
    EXPECT_NE(status.message().find(bad.field), std::string::npos) << status;
  }
}

}  // namespace
}  // namespace noctua
