// Runs and world: keyframe spacing, path-tracking offsets within their bounds, teach links,
// timestamps, the mounting, a clear road, options validation and the example configs.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <set>

#include "core/config/config.h"
#include "core/data/synth/synthesizer.h"
#include "core/util/files.h"
#include "tests/synth/synth_test_util.h"

namespace noctua::synth {
namespace {

TEST(SynthWorld, KeyframesFollowTheTaughtPathWithBoundedOffsets) {
  SynthOptions o = TinyOptions(6, 60);
  o.schedule.repeat_interval_hours = 1.0;
  auto s = MakeSynth(o);
  ASSERT_TRUE(s);
  const RunPlan& teach = s->runs()[0];
  ASSERT_EQ(teach.frames.size(), 60u);
  for (size_t i = 1; i < teach.frames.size(); ++i) {
    const double gap = (teach.frames[i].T_world_vehicle.translation() -
                        teach.frames[i - 1].T_world_vehicle.translation())
                           .norm();
    EXPECT_GE(gap, o.route.keyframe_min_spacing - 0.05);
    EXPECT_LE(gap, o.route.keyframe_max_spacing + 0.05);
    EXPECT_GT(teach.frames[i].timestamp_us, teach.frames[i - 1].timestamp_us);
  }
  double max_lateral = 0, max_heading = 0, max_along = 0;
  for (int r = 1; r < o.runs; ++r) {
    const RunPlan& run = s->runs()[static_cast<size_t>(r)];
    ASSERT_EQ(run.frames.size(), 60u);
    EXPECT_NEAR(run.start_hour, o.schedule.first_repeat_hour + (r - 1), 1e-12);
    for (const Keyframe& k : run.frames) {
      // The link is the nearest teach keyframe by position along the path.
      const Keyframe& t = teach.frames[static_cast<size_t>(k.teach_link)];
      for (const Keyframe& other : teach.frames) {
        EXPECT_LE(std::abs(t.s - k.s), std::abs(other.s - k.s) + 1e-9);
      }
      // Offsets in the teach vertex's frame.
      const SE3 rel = t.T_world_vehicle.Inverse() * k.T_world_vehicle;
      max_lateral = std::max(max_lateral, std::abs(rel.translation().y()));
      max_along = std::max(max_along, std::abs(rel.translation().x()));
      max_heading = std::max(max_heading, std::abs(rel.RollPitchYaw().z()) * 180 / M_PI);
      EXPECT_LT(std::abs(rel.translation().z()), 0.01);
    }
  }
  // Realistic and not pixel-aligned: offsets exist but stay within the configured bounds.
  EXPECT_LE(max_lateral, o.tracking.max_lateral + o.tracking.teach_wobble + 0.05);
  EXPECT_GT(max_lateral, 0.2);
  EXPECT_LE(max_heading, o.tracking.max_heading_deg + 0.6);
  EXPECT_GT(max_heading, 0.3);
  EXPECT_LE(max_along, 0.5 * o.route.keyframe_max_spacing + o.tracking.max_along_track + 0.05);
  EXPECT_GT(max_along, 0.1);
}

TEST(SynthWorld, CameraSitsAsTheInTheDarkMountingSays) {
  auto s = MakeSynth(TinyOptions(1, 4));
  ASSERT_TRUE(s);
  const SE3& T_wv = s->runs()[0].frames[0].T_world_vehicle;
  const SE3 T_wc = s->renderer().CameraPose(T_wv, Eye::kLeft);
  // About 1.5 m up, optical axis forward and about 19 deg down.
  EXPECT_NEAR(T_wc.translation().z(), 1.53, 0.03);
  const Eigen::Vector3d axis = T_wc.rotation().col(2);
  const Eigen::Vector3d forward = T_wv.rotation().col(0);
  EXPECT_NEAR(std::asin(-axis.z()) * 180 / M_PI, 19.3, 0.5);
  EXPECT_GT(axis.dot(forward), 0.9);
  // The right camera is one baseline to the vehicle's right (camera +x).
  const SE3 T_wr = s->renderer().CameraPose(T_wv, Eye::kRight);
  const Eigen::Vector3d b = T_wr.translation() - T_wc.translation();
  EXPECT_NEAR(b.norm(), s->calibration().baseline, 1e-12);
  EXPECT_LT(b.dot(T_wv.rotation().col(1)), -0.2);
}

TEST(SynthWorld, NothingStandsOnTheDrivenPath) {
  auto s = MakeSynth(TinyOptions(4, 40));
  ASSERT_TRUE(s);
  for (const RunPlan& run : s->runs()) {
    for (const Keyframe& k : run.frames) {
      for (double dy : {-1.1, 0.0, 1.1}) {
        for (double dx : {-0.5, 0.5, 1.5}) {
          const Eigen::Vector3d p = k.T_world_vehicle * Eigen::Vector3d(dx, dy, 0);
          Hit h;
          ASSERT_TRUE(s->world().scene().Intersect(
              Ray(p + Eigen::Vector3d(0, 0, 2.5), Eigen::Vector3d(0, 0, -1)), 1e-6, 1e9, &h));
          EXPECT_EQ(h.material, -1) << "something above the road at run " << run.run;
        }
      }
    }
  }
  // The world is populated: hundreds of objects and some lamps.
  EXPECT_GT(s->world().scene().primitives().size(), 100u);
  EXPECT_GT(s->world().scene().lamps().size(), 0u);
}

TEST(SynthWorld, OptionsErrorsNameTheField) {
  SynthOptions o;
  o.route.turn_radius_min = 30;
  o.route.turn_radius_max = 20;
  Status st = o.Validate();
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("synth.route.turn_radius_min"), std::string::npos) << st;
  o = SynthOptions();
  o.lighting.lamp_colour = {1, 1};
  st = o.Validate();
  EXPECT_NE(st.message().find("synth.lighting.lamp_colour"), std::string::npos) << st;
  o = SynthOptions();
  o.tracking.max_lateral = 3;
  EXPECT_NE(o.Validate().message().find("synth.tracking.max_lateral"), std::string::npos);
  // Through the config tree: unknown keys are errors too.
  StatusOr<NoctuaConfig> c = ParseConfig(R"({"synth": {"runs": 0}})", "test");
  EXPECT_FALSE(c.ok());
  c = ParseConfig(R"({"synth": {"lighting": {"lamp_power": 3}}})", "test");
  EXPECT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("lamp_power"), std::string::npos);
}

TEST(SynthWorld, ExampleConfigsParse) {
  const std::filesystem::path dir = std::filesystem::path(NOCTUA_SOURCE_DIR) / "config" / "synth";
  int n = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".json") continue;
    StatusOr<std::string> text = ReadFileToString(entry.path().string());
    ASSERT_TRUE(text.ok());
    StatusOr<NoctuaConfig> c = ParseConfig(*text, entry.path().string());
    EXPECT_TRUE(c.ok()) << c.status();
    ++n;
  }
  EXPECT_GE(n, 2);
}

}  // namespace
}  // namespace noctua::synth
