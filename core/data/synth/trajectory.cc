#include "core/data/synth/trajectory.h"

#include <algorithm>
#include <cmath>

#include "core/data/synth/random.h"

namespace noctua::synth {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
// 2016-08-15 00:00:00 UTC, a summer night of the real dataset's season: the teach day.
constexpr int64_t kEpochMidnight = 1471219200;

// A smooth random function of arclength: a sum of sinusoids, with its peak and its slope.
struct Wave {
  double amp[3] = {0, 0, 0}, freq[3] = {0, 0, 0}, phase[3] = {0, 0, 0};
  double operator()(double s) const {
    double v = 0;
    for (int i = 0; i < 3; ++i) v += amp[i] * std::sin(freq[i] * s + phase[i]);
    return v;
  }
  double Slope(double s) const {
    double v = 0;
    for (int i = 0; i < 3; ++i) v += amp[i] * freq[i] * std::cos(freq[i] * s + phase[i]);
    return v;
  }
  // Random wavelengths in [lambda_lo, lambda_hi] and a total peak of at most `peak`.
  static Wave Random(Rng& rng, double peak, double lambda_lo, double lambda_hi) {
    Wave w;
    double weights[3], sum = 0;
    for (int i = 0; i < 3; ++i) {
      weights[i] = rng.Uniform(0.2, 1.0);
      sum += weights[i];
      w.freq[i] = 2 * kPi / rng.Uniform(lambda_lo, lambda_hi);
      w.phase[i] = rng.Uniform(0, 2 * kPi);
    }
    for (int i = 0; i < 3; ++i) w.amp[i] = peak * weights[i] / sum;
    return w;
  }
};

SE3 VehiclePose(const Route& route, double s, double lateral, double heading_offset, double roll,
                double pitch) {
  const RoutePoint p = route.At(s);
  const Eigen::Vector2d xy = p.position + lateral * p.Left();
  return SE3(RotationFromRollPitchYaw(roll, pitch, p.heading + heading_offset),
             Eigen::Vector3d(xy.x(), xy.y(), 0.0));
}

}  // namespace

double RunStartHour(const SynthScheduleOptions& schedule, int run) {
  if (run == 0) return schedule.teach_hour;
  return schedule.first_repeat_hour + (run - 1) * schedule.repeat_interval_hours;
}

std::vector<double> TeachArclengths(const SynthOptions& options) {
  Rng rng(HashU64(static_cast<uint64_t>(options.seed), 0x7465616368ULL));
  std::vector<double> s(static_cast<size_t>(options.frames));
  s[0] = options.route.lead_in + options.tracking.max_along_track + 1.0;
  for (size_t i = 1; i < s.size(); ++i) {
    s[i] = s[i - 1] +
           rng.Uniform(options.route.keyframe_min_spacing, options.route.keyframe_max_spacing);
  }
  return s;
}

double RequiredRouteLength(const SynthOptions& options, const std::vector<double>& teach_s) {
  return teach_s.back() + options.tracking.max_along_track + options.route.keyframe_max_spacing +
         options.route.extension;
}

std::vector<RunPlan> PlanRuns(const SynthOptions& options, const Route& route,
                              const std::vector<double>& teach_s) {
  const SynthTrackingOptions& tr = options.tracking;
  const uint64_t seed = static_cast<uint64_t>(options.seed);
  std::vector<RunPlan> runs(static_cast<size_t>(options.runs));
  const size_t F = teach_s.size();
  for (int r = 0; r < options.runs; ++r) {
    RunPlan& plan = runs[static_cast<size_t>(r)];
    plan.run = r;
    plan.seed = HashU64(seed, 0x72756eULL, static_cast<uint64_t>(r));
    Rng rng(plan.seed);
    plan.start_hour = RunStartHour(options.schedule, r);
    plan.cloudiness = rng.Uniform(0, options.schedule.max_cloudiness);

    // Arclengths: the teach's own, or a repeat's with its own spacing and an along-track error.
    std::vector<double> s(F);
    Wave lateral, heading_noise, roll, pitch, along;
    double lateral_bias = 0;
    if (r == 0) {
      s = teach_s;
      lateral = Wave::Random(rng, tr.teach_wobble, 40, 120);
    } else {
      std::vector<double> gaps(F - 1);
      double total = 0;
      for (double& g : gaps) {
        g = rng.Uniform(options.route.keyframe_min_spacing, options.route.keyframe_max_spacing);
        total += g;
      }
      const double span = teach_s.back() - teach_s.front();
      s[0] = teach_s.front();
      for (size_t i = 1; i < F; ++i) s[i] = s[i - 1] + gaps[i - 1] * span / total;
      along = Wave::Random(rng, tr.max_along_track * rng.Uniform(0.4, 1.0), 15, 60);
      for (size_t i = 0; i < F; ++i) s[i] += along(s[i]);
      // Lateral: a constant bias plus slow wander, peak within max_lateral.
      const double peak = tr.max_lateral * rng.Uniform(0.5, 1.0);
      lateral_bias = peak * rng.Uniform(-0.5, 0.5);
      lateral = Wave::Random(rng, peak - std::abs(lateral_bias), 70, 240);
      heading_noise = Wave::Random(rng, 0.5 * tr.max_heading_deg * kDeg, 8, 40);
    }
    roll = Wave::Random(rng, tr.roll_pitch_deg * kDeg, 3, 12);
    pitch = Wave::Random(rng, tr.roll_pitch_deg * kDeg, 3, 12);
    const double max_heading = tr.max_heading_deg * kDeg;
    plan.frames.resize(F);
    for (size_t i = 0; i < F; ++i) {
      Keyframe& k = plan.frames[i];
      k.s = s[i];
      k.lateral = options.route.lane_offset + lateral_bias + lateral(s[i]);
      const double psi = std::atan(lateral.Slope(s[i])) + heading_noise(s[i]);
      k.heading_offset = std::clamp(psi, -max_heading, max_heading);
      k.T_world_vehicle =
          VehiclePose(route, k.s, k.lateral, k.heading_offset, roll(s[i]), pitch(s[i]));
      k.hour = plan.start_hour + (s[i] - s[0]) / tr.speed / 3600.0;
      // The hour is local solar time; the file holds UTC (local - offset).
      k.timestamp_us = kEpochMidnight * 1000000 +
                       static_cast<int64_t>(std::llround(
                           (k.hour - options.schedule.utc_offset_hours) * 3.6e9));
      if (r > 0) {
        // The nearest teach keyframe by arclength (teach_s is sorted).
        const auto it = std::lower_bound(teach_s.begin(), teach_s.end(), s[i]);
        size_t j = static_cast<size_t>(it - teach_s.begin());
        if (j == F) j = F - 1;
        if (j > 0 && std::abs(teach_s[j - 1] - s[i]) <= std::abs(teach_s[j] - s[i])) --j;
        k.teach_link = static_cast<int>(j);
      }
    }
  }
  return runs;
}

}  // namespace noctua::synth
