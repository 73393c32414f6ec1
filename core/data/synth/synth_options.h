// The "synth" config section: every parameter of the day/night world renderer (`noctua synth`).
// The camera intrinsics and mounting come from the "camera" section (In-the-Dark defaults);
// this section says at which size they hold (calibration_width x calibration_height), so that
// any output size gets the calibration scaled to it.
// Header-only, like the "data" section, so that core/config holds it without linking the
// renderer.
// Thread-safety: value types.
#ifndef NOCTUA_CORE_DATA_SYNTH_SYNTH_OPTIONS_H_
#define NOCTUA_CORE_DATA_SYNTH_SYNTH_OPTIONS_H_

#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

// The route: a street network path of straights and corner arcs, turning left and right in
// turn so that it never crosses itself.
struct SynthRouteOptions {
  double keyframe_min_spacing = 0.5;  // metres between VT&R keyframes
  double keyframe_max_spacing = 1.0;
  double straight_min = 35.0;  // metres of road between corners
  double straight_max = 110.0;
  double turn_radius_min = 10.0;  // corner arc radius (m)
  double turn_radius_max = 22.0;
  double bend_amplitude_deg = 6.0;  // gentle heading wander along straights
  double road_half_width = 3.6;     // asphalt from the centre line (m)
  double sidewalk_width = 2.4;      // paved strip beyond the kerb (m)
  double lane_offset = -1.7;        // the taught path, left of the centre line (m; right lane)
  double lead_in = 25.0;            // road before the first keyframe (m)
  double extension = 160.0;         // road and scenery beyond the last keyframe (m)
  void VisitFields(FieldVisitor& v);
};

// How a repeat run follows the taught path.
struct SynthTrackingOptions {
  double max_lateral = 1.0;       // metres, peak lateral offset from the taught path
  double max_heading_deg = 4.0;   // peak heading offset
  double max_along_track = 0.35;  // metres of along-track error on top of the keyframe
                                  // spacing differences
  double roll_pitch_deg = 0.4;    // suspension noise, peak
  double teach_wobble = 0.08;     // the teach driver's own lateral wander (m)
  double speed = 1.0;             // metres per second (timestamps, motion blur)
  void VisitFields(FieldVisitor& v);
};

// When the runs happen and where the sun is.
struct SynthScheduleOptions {
  double teach_hour = 11.0;  // local solar time of run 0
  double repeat_interval_hours = 1.0;
  double first_repeat_hour = 12.0;  // local solar time of run 1 (later runs every interval)
  double latitude_deg = 43.78;      // UTIAS, Toronto
  int day_of_year = 230;            // mid August
  // Local time = UTC + this. Timestamps are written in UTC, so a reader applying the same
  // offset (data.pairs.utc_offset_hours, -4 for Toronto in summer) recovers the local hour.
  double utc_offset_hours = -4.0;
  double max_cloudiness = 0.7;      // each run draws an overcast fraction in [0, this]
  void VisitFields(FieldVisitor& v);
};

// What stands along the route.
struct SynthWorldOptions {
  double building_density = 1.0;  // scales buildings per metre of street
  double tree_density = 1.0;
  double vehicle_density = 1.0;    // parked cars and vans
  double clutter_density = 1.0;    // bins, boxes, barriers, benches, signs
  double lamp_spacing_min = 24.0;  // street lamps (m apart along a lit stretch)
  double lamp_spacing_max = 42.0;
  double unlit_fraction = 0.3;  // fraction of the route's stretches without lamps
  bool use_photos = true;       // photographs from the Debian packages below
  std::string opencv_data_dir = "/usr/share/doc/opencv-doc/examples/data";
  std::string skimage_data_dir = "/usr/lib/python3/dist-packages/skimage/data";
  int texture_max_size = 512;  // photos larger than this are downsampled
  void VisitFields(FieldVisitor& v);
};

// Light sources and sky. Radiance units: a white Lambertian surface facing a zenith sun on a
// clear day is about 1.
struct SynthLightingOptions {
  double sun_irradiance = 1.0;
  double sky_irradiance = 0.22;  // hemispherical sky light at high sun
  double night_ambient = 4e-6;   // moon and sky glow with the sun far below the horizon
  double lamp_intensity = 0.01;  // street lamp, radiance x m^2 (1/r^2 fall-off)
  std::vector<double> lamp_colour = {1.0, 0.66, 0.32};  // warm (high-pressure sodium-like)
  double lamp_on_elevation_deg = 1.0;                   // lamps burn while the sun is below this
  double lamp_failure_rate = 0.06;                      // fraction of lamps dark on a given night
  double late_night_dimming = 0.5;    // after midnight: lamps dimmed, sky glow reduced by this
  double headlight_intensity = 0.04;  // per headlight, on axis
  double headlight_on_elevation_deg = 3.0;
  double headlight_spread_deg = 22.0;  // horizontal half width of the beam
  double window_lit_fraction = 0.35;   // lit windows at night
  double window_radiance = 0.0016;
  double fog_distance = 900.0;  // metres for 63% haze by day
  void VisitFields(FieldVisitor& v);
};

// The camera behind the lens: exposure control and noise.
struct SynthSensorOptions {
  double full_well = 12000.0;                    // electrons at saturation, unit gain
  double electrons_per_radiance_second = 2.4e7;  // sensitivity
  double read_noise = 3.5;                       // electrons, before gain
  double adc_noise = 0.35;                       // 8-bit digital numbers, after gain
  double row_noise = 0.6;                        // DN per row at maximum gain (banding)
  double min_exposure_s = 2e-5;
  double max_exposure_s = 1.0 / 15;
  double max_gain = 24.0;
  double ae_target = 0.16;   // mean linear signal the auto exposure aims at
  double vignetting = 0.25;  // relative fall-off at the image corners
  bool glare = true;         // bloom around over-exposed lights
  double glare_strength = 0.06;
  bool motion_blur = true;  // during the exposure, from the vehicle's motion
  void VisitFields(FieldVisitor& v);
};

struct SynthOptions {
  int runs = 31;      // run 0 teaches; runs 1.. repeat it
  int frames = 1000;  // keyframes per run
  int width = 512;    // output images (W x H)
  int height = 384;
  int64_t seed = 1;
  int threads = 0;              // 0: one per hardware thread
  int calibration_width = 512;  // the size that camera.calibration describes
  int calibration_height = 384;
  bool write_depth = true;  // depth/left and depth/right PFM files
  int png_compression_level = 3;
  SynthRouteOptions route;
  SynthTrackingOptions tracking;
  SynthScheduleOptions schedule;
  SynthWorldOptions world;
  SynthLightingOptions lighting;
  SynthSensorOptions sensor;

  // INVALID_ARGUMENT naming the field ("synth.route.turn_radius_min: ...").
  Status Validate() const;
  void VisitFields(FieldVisitor& v);
};

// ---- Implementation -------------------------------------------------------------------

namespace synth_options_internal {

inline Status Positive(const char* field, double v) {
  if (!std::isfinite(v) || v <= 0) {
    return InvalidArgumentError(fmt::format("synth.{}: must be finite and > 0 (got {})", field, v));
  }
  return Status::Ok();
}

inline Status NonNegative(const char* field, double v) {
  if (!std::isfinite(v) || v < 0) {
    return InvalidArgumentError(
        fmt::format("synth.{}: must be finite and >= 0 (got {})", field, v));
  }
  return Status::Ok();
}

inline Status Fraction(const char* field, double v) {
  if (!std::isfinite(v) || v < 0 || v > 1) {
    return InvalidArgumentError(fmt::format("synth.{}: must lie in [0, 1] (got {})", field, v));
  }
  return Status::Ok();
}

inline Status Ordered(const char* lo_field, double lo, const char* hi_field, double hi) {
  if (lo > hi) {
    return InvalidArgumentError(
        fmt::format("synth.{}: must be <= synth.{} ({} > {})", lo_field, hi_field, lo, hi));
  }
  return Status::Ok();
}

}  // namespace synth_options_internal

inline void SynthRouteOptions::VisitFields(FieldVisitor& v) {
  v.Field("keyframe_min_spacing", keyframe_min_spacing, "least distance between keyframes (m)");
  v.Field("keyframe_max_spacing", keyframe_max_spacing, "largest distance between keyframes (m)");
  v.Field("straight_min", straight_min, "shortest straight between corners (m)");
  v.Field("straight_max", straight_max, "longest straight between corners (m)");
  v.Field("turn_radius_min", turn_radius_min, "smallest corner radius (m)");
  v.Field("turn_radius_max", turn_radius_max, "largest corner radius (m)");
  v.Field("bend_amplitude_deg", bend_amplitude_deg, "heading wander along straights (deg)");
  v.Field("road_half_width", road_half_width, "asphalt half width from the centre line (m)");
  v.Field("sidewalk_width", sidewalk_width, "paved strip beyond the kerb (m)");
  v.Field("lane_offset", lane_offset, "taught path left of the centre line (m, < 0: right)");
  v.Field("lead_in", lead_in, "road before the first keyframe (m)");
  v.Field("extension", extension, "road and scenery beyond the last keyframe (m)");
}

inline void SynthTrackingOptions::VisitFields(FieldVisitor& v) {
  v.Field("max_lateral", max_lateral, "peak lateral offset of a repeat from the taught path (m)");
  v.Field("max_heading_deg", max_heading_deg, "peak heading offset of a repeat (deg)");
  v.Field("max_along_track", max_along_track, "peak along-track error of a repeat (m)");
  v.Field("roll_pitch_deg", roll_pitch_deg, "peak roll and pitch from the suspension (deg)");
  v.Field("teach_wobble", teach_wobble, "lateral wander of the teach run itself (m)");
  v.Field("speed", speed, "driving speed (m/s): timestamps and motion blur");
}

inline void SynthScheduleOptions::VisitFields(FieldVisitor& v) {
  v.Field("teach_hour", teach_hour, "local solar time of the teach run (h)");
  v.Field("repeat_interval_hours", repeat_interval_hours, "time between repeat runs (h)");
  v.Field("first_repeat_hour", first_repeat_hour, "local solar time of run 1 (h)");
  v.Field("latitude_deg", latitude_deg, "latitude of the world (deg, for the sun)");
  v.Field("day_of_year", day_of_year, "day of the year of the teach run (1..365)");
  v.Field("utc_offset_hours", utc_offset_hours,
          "local time = UTC + this; timestamps are written in UTC");
  v.Field("max_cloudiness", max_cloudiness, "largest overcast fraction a run may draw");
}

inline void SynthWorldOptions::VisitFields(FieldVisitor& v) {
  v.Field("building_density", building_density, "scale of buildings per metre of street");
  v.Field("tree_density", tree_density, "scale of trees and bushes per metre of street");
  v.Field("vehicle_density", vehicle_density, "scale of parked vehicles per metre of street");
  v.Field("clutter_density", clutter_density, "scale of bins, boxes, signs, benches");
  v.Field("lamp_spacing_min", lamp_spacing_min, "least distance between street lamps (m)");
  v.Field("lamp_spacing_max", lamp_spacing_max, "largest distance between street lamps (m)");
  v.Field("unlit_fraction", unlit_fraction, "fraction of stretches without street lamps");
  v.Field("use_photos", use_photos, "texture with the Debian packages' photographs");
  v.Field("opencv_data_dir", opencv_data_dir, "opencv-doc sample data directory");
  v.Field("skimage_data_dir", skimage_data_dir, "python3-skimage data directory");
  v.Field("texture_max_size", texture_max_size, "photos are downsampled to at most this (px)");
}

inline void SynthLightingOptions::VisitFields(FieldVisitor& v) {
  v.Field("sun_irradiance", sun_irradiance, "direct sun at the zenith, clear sky");
  v.Field("sky_irradiance", sky_irradiance, "hemispherical sky light at high sun");
  v.Field("night_ambient", night_ambient, "ambient light of a moonless city night");
  v.Field("lamp_intensity", lamp_intensity, "street lamp intensity (radiance m^2)");
  v.Field("lamp_colour", lamp_colour, "street lamp colour, linear RGB");
  v.Field("lamp_on_elevation_deg", lamp_on_elevation_deg, "lamps burn below this sun elevation");
  v.Field("lamp_failure_rate", lamp_failure_rate, "fraction of lamps dark on a night");
  v.Field("late_night_dimming", late_night_dimming,
          "fraction by which lamps and sky glow dim from midnight to 05:00");
  v.Field("headlight_intensity", headlight_intensity, "per headlight, on the beam axis");
  v.Field("headlight_on_elevation_deg", headlight_on_elevation_deg,
          "headlights on below this sun elevation");
  v.Field("headlight_spread_deg", headlight_spread_deg, "horizontal half width of the beam");
  v.Field("window_lit_fraction", window_lit_fraction, "fraction of windows lit at night");
  v.Field("window_radiance", window_radiance, "radiance of a lit window");
  v.Field("fog_distance", fog_distance, "haze distance by day (m)");
}

inline void SynthSensorOptions::VisitFields(FieldVisitor& v) {
  v.Field("full_well", full_well, "electrons at saturation, unit gain");
  v.Field("electrons_per_radiance_second", electrons_per_radiance_second,
          "sensitivity: electrons per unit radiance and second");
  v.Field("read_noise", read_noise, "read noise (electrons, before gain)");
  v.Field("adc_noise", adc_noise, "quantiser noise (8-bit DN, after gain)");
  v.Field("row_noise", row_noise, "row banding at maximum gain (8-bit DN)");
  v.Field("min_exposure_s", min_exposure_s, "shortest exposure (s)");
  v.Field("max_exposure_s", max_exposure_s, "longest exposure (s)");
  v.Field("max_gain", max_gain, "largest analogue gain");
  v.Field("ae_target", ae_target, "mean linear signal the auto exposure aims at");
  v.Field("vignetting", vignetting, "relative fall-off at the image corners");
  v.Field("glare", glare, "bloom around over-exposed lights");
  v.Field("glare_strength", glare_strength, "fraction of over-exposure spread as bloom");
  v.Field("motion_blur", motion_blur, "blur from the vehicle's motion during the exposure");
}

inline void SynthOptions::VisitFields(FieldVisitor& v) {
  v.Field("runs", runs, "runs to render: run 0 teaches in daylight, runs 1.. repeat");
  v.Field("frames", frames, "keyframes per run");
  v.Field("width", width, "image width (px)");
  v.Field("height", height, "image height (px)");
  v.Field("seed", seed, "world, paths, lighting and noise all follow from this");
  v.Field("threads", threads, "render threads (0: one per hardware thread)");
  v.Field("calibration_width", calibration_width, "image width that camera.calibration is for");
  v.Field("calibration_height", calibration_height, "image height that camera.calibration is for");
  v.Field("write_depth", write_depth, "write ground-truth depth (PFM) for every image");
  v.Field("png_compression_level", png_compression_level, "zlib level of the PNGs (0..9)");
  v.Nested("route", route, "the road network path the runs follow");
  v.Nested("tracking", tracking, "path-tracking offsets of the repeat runs");
  v.Nested("schedule", schedule, "times of the runs and the sun");
  v.Nested("world", world, "what stands along the route, and its textures");
  v.Nested("lighting", lighting, "sun, sky, street lamps, headlights, windows");
  v.Nested("sensor", sensor, "exposure control and sensor noise");
}

inline Status SynthOptions::Validate() const {
  using namespace synth_options_internal;  // NOLINT(build/namespaces)
  if (runs < 1) return InvalidArgumentError("synth.runs: must be >= 1");
  if (frames < 2) return InvalidArgumentError("synth.frames: must be >= 2");
  if (width < 16 || height < 16 || width > 8192 || height > 8192) {
    return InvalidArgumentError(fmt::format(
        "synth.width, synth.height: must lie in [16, 8192] (got {} x {})", width, height));
  }
  if (threads < 0) return InvalidArgumentError("synth.threads: must be >= 0");
  if (calibration_width < 1 || calibration_height < 1) {
    return InvalidArgumentError("synth.calibration_width, calibration_height: must be >= 1");
  }
  if (png_compression_level < 0 || png_compression_level > 9) {
    return InvalidArgumentError("synth.png_compression_level: must lie in [0, 9]");
  }
  const SynthRouteOptions& r = route;
  NOCTUA_RETURN_IF_ERROR(Positive("route.keyframe_min_spacing", r.keyframe_min_spacing));
  NOCTUA_RETURN_IF_ERROR(Ordered("route.keyframe_min_spacing", r.keyframe_min_spacing,
                                 "route.keyframe_max_spacing", r.keyframe_max_spacing));
  NOCTUA_RETURN_IF_ERROR(Positive("route.straight_min", r.straight_min));
  NOCTUA_RETURN_IF_ERROR(
      Ordered("route.straight_min", r.straight_min, "route.straight_max", r.straight_max));
  NOCTUA_RETURN_IF_ERROR(Positive("route.turn_radius_min", r.turn_radius_min));
  NOCTUA_RETURN_IF_ERROR(Ordered("route.turn_radius_min", r.turn_radius_min,
                                 "route.turn_radius_max", r.turn_radius_max));
  if (r.turn_radius_min < r.road_half_width + r.sidewalk_width) {
    return InvalidArgumentError(
        "synth.route.turn_radius_min: must be >= road_half_width + sidewalk_width");
  }
  NOCTUA_RETURN_IF_ERROR(NonNegative("route.bend_amplitude_deg", r.bend_amplitude_deg));
  if (r.bend_amplitude_deg > 12) {
    return InvalidArgumentError("synth.route.bend_amplitude_deg: must be <= 12");
  }
  NOCTUA_RETURN_IF_ERROR(Positive("route.road_half_width", r.road_half_width));
  NOCTUA_RETURN_IF_ERROR(NonNegative("route.sidewalk_width", r.sidewalk_width));
  if (!std::isfinite(r.lane_offset) || std::abs(r.lane_offset) > r.road_half_width - 0.5) {
    return InvalidArgumentError(
        "synth.route.lane_offset: |lane_offset| must be <= road_half_width - 0.5");
  }
  NOCTUA_RETURN_IF_ERROR(NonNegative("route.lead_in", r.lead_in));
  NOCTUA_RETURN_IF_ERROR(NonNegative("route.extension", r.extension));

  const SynthTrackingOptions& t = tracking;
  NOCTUA_RETURN_IF_ERROR(NonNegative("tracking.max_lateral", t.max_lateral));
  if (std::abs(route.lane_offset) + t.max_lateral > route.road_half_width) {
    return InvalidArgumentError(
        "synth.tracking.max_lateral: the repeats would leave the road (|lane_offset| + "
        "max_lateral > road_half_width)");
  }
  NOCTUA_RETURN_IF_ERROR(NonNegative("tracking.max_heading_deg", t.max_heading_deg));
  if (t.max_heading_deg > 20) {
    return InvalidArgumentError("synth.tracking.max_heading_deg: must be <= 20");
  }
  NOCTUA_RETURN_IF_ERROR(NonNegative("tracking.max_along_track", t.max_along_track));
  NOCTUA_RETURN_IF_ERROR(NonNegative("tracking.roll_pitch_deg", t.roll_pitch_deg));
  NOCTUA_RETURN_IF_ERROR(NonNegative("tracking.teach_wobble", t.teach_wobble));
  NOCTUA_RETURN_IF_ERROR(Positive("tracking.speed", t.speed));

  const SynthScheduleOptions& s = schedule;
  if (!std::isfinite(s.teach_hour) || !std::isfinite(s.first_repeat_hour)) {
    return InvalidArgumentError("synth.schedule: hours must be finite");
  }
  NOCTUA_RETURN_IF_ERROR(NonNegative("schedule.repeat_interval_hours", s.repeat_interval_hours));
  if (!std::isfinite(s.latitude_deg) || std::abs(s.latitude_deg) > 89) {
    return InvalidArgumentError("synth.schedule.latitude_deg: must lie in [-89, 89]");
  }
  if (s.day_of_year < 1 || s.day_of_year > 366) {
    return InvalidArgumentError("synth.schedule.day_of_year: must lie in [1, 366]");
  }
  NOCTUA_RETURN_IF_ERROR(Fraction("schedule.max_cloudiness", s.max_cloudiness));

  const SynthWorldOptions& w = world;
  NOCTUA_RETURN_IF_ERROR(NonNegative("world.building_density", w.building_density));
  NOCTUA_RETURN_IF_ERROR(NonNegative("world.tree_density", w.tree_density));
  NOCTUA_RETURN_IF_ERROR(NonNegative("world.vehicle_density", w.vehicle_density));
  NOCTUA_RETURN_IF_ERROR(NonNegative("world.clutter_density", w.clutter_density));
  NOCTUA_RETURN_IF_ERROR(Positive("world.lamp_spacing_min", w.lamp_spacing_min));
  NOCTUA_RETURN_IF_ERROR(Ordered("world.lamp_spacing_min", w.lamp_spacing_min,
                                 "world.lamp_spacing_max", w.lamp_spacing_max));
  NOCTUA_RETURN_IF_ERROR(Fraction("world.unlit_fraction", w.unlit_fraction));
  if (w.texture_max_size < 16 || w.texture_max_size > 4096) {
    return InvalidArgumentError("synth.world.texture_max_size: must lie in [16, 4096]");
  }

  const SynthLightingOptions& l = lighting;
  NOCTUA_RETURN_IF_ERROR(NonNegative("lighting.sun_irradiance", l.sun_irradiance));
  NOCTUA_RETURN_IF_ERROR(NonNegative("lighting.sky_irradiance", l.sky_irradiance));
  NOCTUA_RETURN_IF_ERROR(NonNegative("lighting.night_ambient", l.night_ambient));
  NOCTUA_RETURN_IF_ERROR(NonNegative("lighting.lamp_intensity", l.lamp_intensity));
  if (l.lamp_colour.size() != 3) {
    return InvalidArgumentError("synth.lighting.lamp_colour: expected 3 numbers (linear RGB)");
  }
  for (double c : l.lamp_colour) NOCTUA_RETURN_IF_ERROR(NonNegative("lighting.lamp_colour", c));
  NOCTUA_RETURN_IF_ERROR(Fraction("lighting.lamp_failure_rate", l.lamp_failure_rate));
  NOCTUA_RETURN_IF_ERROR(Fraction("lighting.late_night_dimming", l.late_night_dimming));
  NOCTUA_RETURN_IF_ERROR(NonNegative("lighting.headlight_intensity", l.headlight_intensity));
  if (!std::isfinite(l.headlight_spread_deg) || l.headlight_spread_deg < 1 ||
      l.headlight_spread_deg > 80) {
    return InvalidArgumentError("synth.lighting.headlight_spread_deg: must lie in [1, 80]");
  }
  if (!std::isfinite(l.lamp_on_elevation_deg) || !std::isfinite(l.headlight_on_elevation_deg)) {
    return InvalidArgumentError("synth.lighting: elevations must be finite");
  }
  NOCTUA_RETURN_IF_ERROR(Fraction("lighting.window_lit_fraction", l.window_lit_fraction));
  NOCTUA_RETURN_IF_ERROR(NonNegative("lighting.window_radiance", l.window_radiance));
  NOCTUA_RETURN_IF_ERROR(Positive("lighting.fog_distance", l.fog_distance));

  const SynthSensorOptions& c = sensor;
  NOCTUA_RETURN_IF_ERROR(Positive("sensor.full_well", c.full_well));
  NOCTUA_RETURN_IF_ERROR(
      Positive("sensor.electrons_per_radiance_second", c.electrons_per_radiance_second));
  NOCTUA_RETURN_IF_ERROR(NonNegative("sensor.read_noise", c.read_noise));
  NOCTUA_RETURN_IF_ERROR(NonNegative("sensor.adc_noise", c.adc_noise));
  NOCTUA_RETURN_IF_ERROR(NonNegative("sensor.row_noise", c.row_noise));
  NOCTUA_RETURN_IF_ERROR(Positive("sensor.min_exposure_s", c.min_exposure_s));
  NOCTUA_RETURN_IF_ERROR(Ordered("sensor.min_exposure_s", c.min_exposure_s, "sensor.max_exposure_s",
                                 c.max_exposure_s));
  if (!std::isfinite(c.max_gain) || c.max_gain < 1) {
    return InvalidArgumentError("synth.sensor.max_gain: must be >= 1");
  }
  if (!std::isfinite(c.ae_target) || c.ae_target <= 0 || c.ae_target >= 1) {
    return InvalidArgumentError("synth.sensor.ae_target: must lie in (0, 1)");
  }
  NOCTUA_RETURN_IF_ERROR(Fraction("sensor.vignetting", c.vignetting));
  NOCTUA_RETURN_IF_ERROR(NonNegative("sensor.glare_strength", c.glare_strength));
  return Status::Ok();
}

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_SYNTH_SYNTH_OPTIONS_H_
