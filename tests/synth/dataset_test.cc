// A tiny render end to end: files present and readable through the layout reader, the right
// counts, sizes and calibration, depth where the images are, seed determinism.
#include <gtest/gtest.h>

#include <filesystem>

#include "core/data/image_codec.h"
#include "core/data/synth/preview.h"
#include "core/data/synth/synthesizer.h"
#include "core/data/utias_layout.h"
#include "core/util/files.h"
#include "tests/synth/synth_test_util.h"

namespace noctua::synth {
namespace {

TEST(SynthDataset, TinyRenderWritesTheLayoutAndReadsBack) {
  SynthOptions o = TinyOptions(3, 8);
  auto synth = MakeSynth(o);
  ASSERT_TRUE(synth);
  const std::string root = ScratchDir("tiny");
  int calls = 0;
  StatusOr<RenderSummary> summary = RenderDataset(*synth, root, [&](int done, int total) {
    EXPECT_LE(done, total);
    ++calls;
  });
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->frames, 24);
  EXPECT_EQ(calls, 24);

  UtiasReadOptions ro;
  ro.require_depth = true;
  StatusOr<UtiasDataset> data = ReadUtiasDataset(root, ro);
  ASSERT_TRUE(data.ok()) << data.status();
  ASSERT_EQ(data->runs.size(), 3u);
  EXPECT_TRUE(data->calibration_from_file);
  EXPECT_EQ(data->calibration.width, 128);
  EXPECT_EQ(data->calibration.height, 96);
  // In-the-Dark intrinsics scaled to 128 x 96.
  EXPECT_NEAR(data->calibration.stereo.fu, 387.777 / 4, 1e-9);
  EXPECT_NEAR(data->calibration.stereo.cu, (257.446 + 0.5) / 4 - 0.5, 1e-9);
  EXPECT_NEAR(data->calibration.stereo.baseline, 0.239965, 1e-12);
  for (const RunData& run : data->runs) {
    EXPECT_EQ(run.poses.size(), 8u);
    EXPECT_TRUE(run.has_depth);
    EXPECT_EQ(run.timestamps_ns.size(), 8u);
    EXPECT_EQ(run.gps.size(), 8u);
    EXPECT_EQ(run.edges.size(), run.run == 0 ? 7u : 8u);
    for (int pose : run.poses) {
      const VertexId v{run.run, pose};
      for (StereoSide side : {StereoSide::kLeft, StereoSide::kRight}) {
        StatusOr<Image> img = ReadImageFile(data->layout.ImagePath(v, side));
        ASSERT_TRUE(img.ok()) << img.status();
        EXPECT_EQ(img->width(), 128);
        EXPECT_EQ(img->height(), 96);
        EXPECT_EQ(img->channels(), 3);
        StatusOr<FloatImage> depth = ReadDepthFile(data->layout.DepthPath(v, side), 128, 96);
        ASSERT_TRUE(depth.ok()) << depth.status();
        // The camera looks down at the ground: the lower half is all at finite depth.
        for (int x = 0; x < 128; x += 7) EXPECT_TRUE(std::isfinite(depth->at(x, 90)));
      }
    }
  }
  // The edges read back are the synthesizer's to the last digit.
  for (const RunData& run : data->runs) {
    const std::vector<PoseGraphEdge> mine = synth->Edges(run.run);
    ASSERT_EQ(mine.size(), run.edges.size());
    for (size_t i = 0; i < mine.size(); ++i) {
      EXPECT_EQ(mine[i].own, run.edges[i].own);
      EXPECT_EQ(mine[i].other, run.edges[i].other);
      EXPECT_EQ(mine[i].T_row_major, run.edges[i].T_row_major);
    }
  }
}

TEST(SynthDataset, SameSeedSameBytesDifferentSeedDifferentImages) {
  const SynthOptions o = TinyOptions(2, 4, 21);
  auto a = MakeSynth(o);
  auto b = MakeSynth(o);
  ASSERT_TRUE(a && b);
  for (int run = 0; run < 2; ++run) {
    const StereoFrame fa = a->RenderFrame(run, 2, 1);
    const StereoFrame fb = b->RenderFrame(run, 2, 3);  // other thread count, same result
    EXPECT_TRUE(fa.left == fb.left);
    EXPECT_TRUE(fa.right == fb.right);
    EXPECT_TRUE(fa.depth_left == fb.depth_left);
  }
  // Whole datasets, byte for byte (1 thread against 2).
  SynthOptions o1 = o;
  o1.threads = 1;
  auto c = MakeSynth(o1);
  const std::string ra = ScratchDir("det_a"), rb = ScratchDir("det_b");
  ASSERT_TRUE(RenderDataset(*a, ra).ok());
  ASSERT_TRUE(RenderDataset(*c, rb).ok());
  int files = 0;
  for (const auto& e : std::filesystem::recursive_directory_iterator(ra)) {
    if (!e.is_regular_file()) continue;
    const std::string rel = std::filesystem::relative(e.path(), ra).string();
    StatusOr<std::string> x = ReadFileToString(e.path().string());
    StatusOr<std::string> y = ReadFileToString(rb + "/" + rel);
    ASSERT_TRUE(x.ok() && y.ok()) << rel;
    EXPECT_TRUE(*x == *y) << rel;
    ++files;
  }
  EXPECT_GT(files, 2 * 4 * 4);
  // Another seed: another world.
  auto d = MakeSynth(TinyOptions(2, 4, 22));
  ASSERT_TRUE(d);
  EXPECT_FALSE(a->RenderFrame(0, 2).left == d->RenderFrame(0, 2).left);
}

TEST(SynthDataset, PreviewSheetHasThreeColumnsOfPlaces) {
  SynthOptions o = TinyOptions(1, 10);
  auto s = MakeSynth(o);
  ASSERT_TRUE(s);
  const std::string path = ScratchDir("preview") + "/sheet.png";
  ASSERT_TRUE(WriteContactSheet(*s, path, 2, 2).ok());
  StatusOr<Image> sheet = ReadImageFile(path);
  ASSERT_TRUE(sheet.ok()) << sheet.status();
  EXPECT_EQ(sheet->width(), 3 * 128 + 4 * 4);
  EXPECT_EQ(sheet->height(), 2 * 96 + 3 * 4);
  // Day column brighter than the night column.
  double day = 0, night = 0;
  for (int y = 4; y < 100; ++y) {
    for (int x = 0; x < 128; ++x) {
      day += sheet->at(4 + x, y, 1);
      night += sheet->at(4 + 2 * 132 + x, y, 1);
    }
  }
  EXPECT_GT(day, 2 * night);
  // Dusk is when the sun is 3 degrees down, after the teach hour.
  const double dusk = HourOfSunElevation(o, o.schedule.teach_hour, -3.0);
  EXPECT_GT(dusk, 19.0);
  EXPECT_LT(dusk, 21.5);
}

}  // namespace
}  // namespace noctua::synth
