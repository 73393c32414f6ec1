// The light of one moment: the sun's direction from the time of day (solar declination and
// hour angle at the configured latitude), direct sun and sky light through the day and the
// twilights, the night's low ambient, whether street lamps and headlights burn, and how many
// windows are lit. Radiance units as in SynthLightingOptions.
// Thread-safety: value types; the function is pure.
#ifndef NOCTUA_CORE_DATA_SYNTH_ENVIRONMENT_H_
#define NOCTUA_CORE_DATA_SYNTH_ENVIRONMENT_H_

#include <Eigen/Core>
#include <cstdint>

#include "core/data/synth/synth_options.h"
#include "core/geometry/sun.h"  // SunPosition, SunDirection
#include "core/data/synth/texture.h"

namespace noctua::synth {

struct Environment {
  double hour = 12;  // since the teach day's midnight
  double sun_elevation_deg = 0;
  double sun_azimuth_deg = 0;                          // clockwise from north
  Eigen::Vector3d sun_dir = Eigen::Vector3d::UnitZ();  // towards the sun (world)
  Rgb sun;                      // direct irradiance on a surface facing the sun
  Rgb sky;                      // hemispherical sky irradiance on an upward surface
  Rgb bounce;                   // light reflected by the ground, onto downward surfaces
  Rgb sky_zenith, sky_horizon;  // background radiance
  Rgb fog_colour;
  double fog_distance = 900;
  double lamp_level = 0;  // 0 off .. 1 fully on
  bool headlights = false;
  double window_lit_fraction = 0;  // of windows, at this hour
  double cloudiness = 0;
  uint64_t run_seed = 0;  // per-run draws (failed lamps, which windows are lit)
};

// The environment at `hour` for a run with `cloudiness` and `run_seed`.
Environment MakeEnvironment(const SynthOptions& options, double hour, double cloudiness,
                            uint64_t run_seed);

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_ENVIRONMENT_H_
