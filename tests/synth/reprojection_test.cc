// The pose-graph check: for rendered pairs, source pixels back-projected with their
// true depth (read from the depth files), moved by T_target_source built from the transforms
// files (read back through the layout reader, converted to the camera frame with the
// mounting), and projected into the target, land where the renderer's own ray hit of the
// source pixel projects in the target camera (sub-pixel), and on the surface the target
// camera sees there (its depth file).
#include <gtest/gtest.h>

#include <cmath>

#include "core/data/synth/synthesizer.h"
#include "core/data/utias_layout.h"
#include "core/geometry/frames.h"
#include "tests/synth/synth_test_util.h"

namespace noctua::synth {
namespace {

struct Agreement {
  int projected = 0;     // source pixels whose point lies in front of the target camera
  int visible = 0;       // ... inside the target image and seen by it (its ray agrees)
  int depth_agrees = 0;  // ... and the target's depth file at the nearest pixel agrees
  double max_pixel_error = 0;
};

// Checks pixels on a grid of the source left image of `source` against `target`.
// `strict`: also expect the visible points to agree (off for a deliberately wrong pose).
Agreement CheckPair(const Synthesizer& synth, const UtiasDataset& data, VertexId source,
                    VertexId target, const RelativePose& T_ts, bool strict = true) {
  Agreement a;
  const DatasetCalibration& cal = data.calibration;
  StatusOr<StereoCamera> cam = StereoCamera::Create(cal.stereo);
  EXPECT_TRUE(cam.ok());
  StatusOr<FloatImage> depth_s =
      ReadDepthFile(data.layout.DepthPath(source, StereoSide::kLeft), cal.width, cal.height);
  StatusOr<FloatImage> depth_t =
      ReadDepthFile(data.layout.DepthPath(target, StereoSide::kLeft), cal.width, cal.height);
  EXPECT_TRUE(depth_s.ok()) << depth_s.status();
  EXPECT_TRUE(depth_t.ok()) << depth_t.status();
  if (!depth_s.ok() || !depth_t.ok()) return a;
  const auto& runs = synth.runs();
  const SE3 T_w_src = synth.renderer().CameraPose(runs[static_cast<size_t>(source.run)]
                                                      .frames[static_cast<size_t>(source.pose)]
                                                      .T_world_vehicle,
                                                  Eye::kLeft);
  const SE3 T_w_tgt = synth.renderer().CameraPose(runs[static_cast<size_t>(target.run)]
                                                      .frames[static_cast<size_t>(target.pose)]
                                                      .T_world_vehicle,
                                                  Eye::kLeft);
  const double fb = cal.stereo.fu * cal.stereo.baseline;
  for (int v = 2; v < cal.height; v += 6) {
    for (int u = 3; u < cal.width; u += 6) {
      const float z = depth_s->at(u, v);
      if (!std::isfinite(z)) continue;
      // Back-project with the true depth as a disparity, move, project.
      const Eigen::Vector3d p_s = cam->BackProject(u, v, fb / z);
      const Eigen::Vector3d p_t = T_ts.Apply(p_s);
      if (p_t.z() < 0.5) continue;
      const Eigen::Vector3d uvd = cam->Project(p_t);
      // The renderer's own hit of that source pixel, projected with the true poses.
      Eigen::Vector3d X;
      double hit_depth;
      EXPECT_TRUE(synth.renderer().CastPixel(T_w_src, u, v, &X, &hit_depth));
      EXPECT_NEAR(hit_depth, z, 1e-4 * z);
      const Eigen::Vector3d q = cam->Project(T_w_tgt.Inverse() * X);
      const double err = std::hypot(q.x() - uvd.x(), q.y() - uvd.y());
      a.max_pixel_error = std::max(a.max_pixel_error, err);
      ++a.projected;
      // Inside the target and not hidden: the target's depth there is p_t's depth.
      const int ut = static_cast<int>(std::lround(uvd.x())),
                vt = static_cast<int>(std::lround(uvd.y()));
      if (ut < 0 || vt < 0 || ut >= cal.width || vt >= cal.height) continue;
      // Compare the target's own ray hit at the exact sub-pixel position.
      Eigen::Vector3d Y;
      double zt;
      if (synth.renderer().CastPixel(T_w_tgt, uvd.x(), uvd.y(), &Y, &zt) &&
          std::abs(zt - p_t.z()) < 0.01 * p_t.z()) {
        if (strict) {
          EXPECT_LT((Y - X).norm(), 0.01 * p_t.z() + 1e-3);
        }
        // The depth file at the nearest pixel centre (another surface at depth edges).
        if (std::abs(depth_t->at(ut, vt) - p_t.z()) < 0.05 * p_t.z()) ++a.depth_agrees;
        ++a.visible;
      }
    }
  }
  return a;
}

TEST(SynthReprojection, WrittenEdgesMoveTruePointsOntoTheSameScenePoint) {
  SynthOptions o = TinyOptions(3, 10);
  auto synth = MakeSynth(o);
  ASSERT_TRUE(synth);
  const std::string root = ScratchDir("reprojection");
  StatusOr<RenderSummary> summary = RenderDataset(*synth, root);
  ASSERT_TRUE(summary.ok()) << summary.status();

  UtiasReadOptions ro;
  ro.require_depth = true;
  StatusOr<UtiasDataset> data = ReadUtiasDataset(root, ro);
  ASSERT_TRUE(data.ok()) << data.status();
  StatusOr<CameraMounting> mounting = data->calibration.Mounting();
  ASSERT_TRUE(mounting.ok());

  int pairs = 0, visible = 0;
  for (const RunData& run : data->runs) {
    for (const PoseGraphEdge& e : run.edges) {
      // Rows map own -> other (p_other = T p_own). Take other as the source (the teach
      // vertex for spatial rows, the next keyframe for temporal rows) and own as the target:
      // T_target_source = T_own_other = T^-1.
      const VehicleRelativePose T_v(e.T_other_own().Inverse());
      const RelativePose T_ts = mounting->ToCamera(T_v);
      const Agreement a = CheckPair(*synth, *data, e.other, e.own, T_ts);
      EXPECT_GT(a.projected, 100) << ToString(e.own);
      EXPECT_LT(a.max_pixel_error, 0.05) << ToString(e.own) << " -> " << ToString(e.other);
      visible += a.visible;
      EXPECT_GT(a.depth_agrees, 0.85 * a.visible) << ToString(e.own);
      ++pairs;
      // And the reverse direction through the same edge.
      const Agreement b = CheckPair(*synth, *data, e.own, e.other,
                                    mounting->ToCamera(VehicleRelativePose(e.T_other_own())));
      EXPECT_LT(b.max_pixel_error, 0.05);
    }
  }
  EXPECT_EQ(pairs, 9 + 10 + 10);
  EXPECT_GT(visible, pairs * 50);
}

TEST(SynthReprojection, AWrongDirectionWouldBeCaught) {
  // The check is not vacuous: using the edge as T_target_source the other way round misses by
  // pixels for a repeat vertex offset from its teach vertex.
  SynthOptions o = TinyOptions(2, 6);
  auto synth = MakeSynth(o);
  ASSERT_TRUE(synth);
  const std::string root = ScratchDir("direction");
  ASSERT_TRUE(RenderDataset(*synth, root).ok());
  StatusOr<UtiasDataset> data = ReadUtiasDataset(root);
  ASSERT_TRUE(data.ok()) << data.status();
  const CameraMounting mounting = *data->calibration.Mounting();
  // The repeat vertex farthest from its teach vertex.
  const PoseGraphEdge* far = &data->runs[1].edges[0];
  for (const PoseGraphEdge& c : data->runs[1].edges) {
    if (c.T_other_own().translation().norm() > far->T_other_own().translation().norm()) far = &c;
  }
  const PoseGraphEdge& e = *far;
  ASSERT_GT(e.T_other_own().translation().norm(), 0.15);
  const Agreement wrong = CheckPair(*synth, *data, e.other, e.own,
                                    mounting.ToCamera(VehicleRelativePose(e.T_other_own())), false);
  EXPECT_GT(wrong.max_pixel_error, 1.0);
}

}  // namespace
}  // namespace noctua::synth
