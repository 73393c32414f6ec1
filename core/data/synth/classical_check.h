// How hard the rendered nights are, measured with a plain classical pipeline (the issue's
// acceptance test for the world): for pairs (teach keyframe = source, repeat keyframe =
// target) linked in the pose graph, OpenCV SIFT on the left images, ratio-test matching,
// StereoSGBM disparity at the public parameters (docs/data.md, Disparity) for 3D points at the
// keypoints (nearest-neighbour lookup), RANSAC + SVD (core/geometry/ransac.h), and the
// path-following errors of core/geometry/path_errors.h (success: within 0.25 m and 2 deg).
// Thread-safety: RunClassicalCheck uses its own threads; call it from one thread.
#ifndef NOCTUA_CORE_DATA_SYNTH_CLASSICAL_CHECK_H_
#define NOCTUA_CORE_DATA_SYNTH_CLASSICAL_CHECK_H_

#include <string>
#include <vector>

#include "core/data/data_options.h"
#include "core/data/synth/synthesizer.h"
#include "core/geometry/path_errors.h"
#include "core/geometry/ransac.h"
#include "core/util/status.h"

namespace noctua::synth {

struct ClassicalCheckOptions {
  int pairs_per_run = 12;      // repeat keyframes per run, evenly spaced along the route
  int sift_features = 2000;    // SIFT keypoints per image (0: all)
  double ratio = 0.8;          // Lowe's ratio test
  RansacOptions ransac;        // the project's defaults unless set
  SgbmOptions sgbm;            // the public parameters (docs/data.md, Disparity)
  SuccessCriterion criterion;  // 0.25 m, 2 deg
  int threads = 0;             // 0: hardware concurrency
};

// Light conditions of the repeat images.
enum class LightCondition { kDay, kTwilight, kNight, kDeepNight };
const char* LightConditionName(LightCondition c);
// Day: sun above the horizon; twilight: down to 12 deg below; night: darker, before
// midnight; deep night: darker, from midnight to dawn (lamps dimmed, most windows dark).
LightCondition ClassifyLight(double sun_elevation_deg, double hour_of_day);

struct RunCheck {
  int run = 0;
  double hour = 0;               // local solar time of the run's first image (0..24)
  double sun_elevation_deg = 0;  // at the run's middle image
  LightCondition condition = LightCondition::kDay;
  PathErrorSummary summary;
  double mean_matches = 0;  // ratio-test matches with valid disparity on both sides
};

struct ClassicalCheckReport {
  std::vector<RunCheck> runs;
  // Over all pairs of runs in each condition (index: LightCondition).
  PathErrorSummary by_condition[4];
  // A Markdown table of every run and of the conditions.
  std::string Table() const;
};

StatusOr<ClassicalCheckReport> RunClassicalCheck(const Synthesizer& synth,
                                                 const ClassicalCheckOptions& options);

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_CLASSICAL_CHECK_H_
