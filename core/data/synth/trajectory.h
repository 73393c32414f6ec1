// The runs of a rendered dataset: the teach run's keyframes along the route (every 0.5 to
// 1 m, as VT&R keeps them) and, for every repeat run, keyframes that follow the taught path
// with path-tracking errors (smooth lateral offsets, heading offsets, along-track shifts,
// suspension roll and pitch), each linked to its nearest teach keyframe.
// Thread-safety: value types; the functions are pure.
#ifndef NOCTUA_CORE_DATA_SYNTH_TRAJECTORY_H_
#define NOCTUA_CORE_DATA_SYNTH_TRAJECTORY_H_

#include <cstdint>
#include <vector>

#include "core/data/synth/route.h"
#include "core/data/synth/synth_options.h"
#include "core/geometry/se3.h"

namespace noctua::synth {

struct Keyframe {
  double s = 0;               // arclength along the route of the vehicle's position
  double lateral = 0;         // left of the centre line (m)
  double heading_offset = 0;  // radians, relative to the route's heading
  SE3 T_world_vehicle;        // vehicle: x forward, y left, z up; world: x east, y north, z up
  double hour = 0;            // local solar time in hours since the teach day's midnight
  int64_t timestamp_us = 0;   // Unix time in microseconds
  int teach_link = -1;        // repeat runs: the nearest teach keyframe; teach run: -1
};

struct RunPlan {
  int run = 0;
  double start_hour = 0;
  double cloudiness = 0;  // overcast fraction of this run
  uint64_t seed = 0;      // the run's own stream (noise, lamp failures, windows)
  std::vector<Keyframe> frames;
};

// The teach run's keyframe arclengths (from route.lead_in on), `frames` of them.
std::vector<double> TeachArclengths(const SynthOptions& options);
// Route length needed for these keyframes plus lead-in, extension and tracking margins.
double RequiredRouteLength(const SynthOptions& options, const std::vector<double>& teach_s);

// All runs: run 0 teaches, runs 1..options.runs-1 repeat.
std::vector<RunPlan> PlanRuns(const SynthOptions& options, const Route& route,
                              const std::vector<double>& teach_s);

// The hour (since the teach day's midnight) of run `run`'s first keyframe.
double RunStartHour(const SynthScheduleOptions& schedule, int run);

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_TRAJECTORY_H_
