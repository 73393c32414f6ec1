#include "core/data/synth/environment.h"

#include <algorithm>
#include <cmath>

namespace noctua::synth {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

Rgb Lerp(const Rgb& a, const Rgb& b, double t) {
  const float f = static_cast<float>(std::clamp(t, 0.0, 1.0));
  return a * (1 - f) + b * f;
}

}  // namespace

Environment MakeEnvironment(const SynthOptions& options, double hour, double cloudiness,
                            uint64_t run_seed) {
  const SynthLightingOptions& L = options.lighting;
  Environment env;
  env.hour = hour;
  env.cloudiness = cloudiness;
  env.run_seed = run_seed;
  const int day = options.schedule.day_of_year + static_cast<int>(std::floor(hour / 24.0));
  const double hod = hour - 24.0 * std::floor(hour / 24.0);
  env.sun_dir = SunDirection(options.schedule.latitude_deg, day, hod).normalized();
  SunPosition(options.schedule.latitude_deg, day, hod, &env.sun_elevation_deg,
              &env.sun_azimuth_deg);
  const double e = env.sun_elevation_deg;
  const double sin_e = std::max(0.0, std::sin(e * kDeg));

  // Direct sun: air-mass attenuation (Kasten-Young), reddening at low sun, clouds.
  if (e > -0.5) {
    const double ee = std::max(e, 0.0);
    const double air_mass = 1.0 / (std::sin(ee * kDeg) + 0.50572 * std::pow(ee + 6.07995, -1.6364));
    const double transmit = std::pow(0.7, std::pow(air_mass, 0.678)) / 0.7;
    const double horizon = std::clamp((e + 0.5) / 1.5, 0.0, 1.0);  // the disc sets
    const double warm = std::sqrt(std::min(1.0, sin_e / 0.5));
    const Rgb colour(1.0f, static_cast<float>(0.72 + 0.26 * warm),
                     static_cast<float>(0.45 + 0.52 * warm));
    env.sun = colour *
              static_cast<float>(L.sun_irradiance * transmit * horizon * (1.0 - 0.88 * cloudiness));
  }
  // Sky light: a power of the sun's height by day, a tenfold drop per 3.2 degrees below the
  // horizon (civil twilight ends about a hundred times darker than sunset).
  double sky_level;
  const double at_horizon = 0.03;
  if (e >= 0) {
    sky_level = at_horizon + (1 - at_horizon) * std::pow(sin_e, 0.7);
  } else {
    sky_level = at_horizon * std::pow(10.0, e / 3.2);
  }
  sky_level *= L.sky_irradiance * (1.0 + 0.35 * cloudiness);
  const double twilight = std::clamp(1.0 - std::abs(e) / 8.0, 0.0, 1.0);  // warm sky near sunset
  const Rgb day_sky(0.55f, 0.70f, 1.0f), overcast(0.85f, 0.88f, 0.92f);
  const Rgb sky_tint = Lerp(Lerp(day_sky, overcast, cloudiness), Rgb(1.0f, 0.65f, 0.45f),
                            0.6 * twilight * (e < 4 ? 1.0 : 0.0));
  const Rgb night_glow(0.9f, 0.75f, 0.6f);  // city sky glow is orange-ish
  // After midnight the city sleeps: street lamps are dimmed and the sky glow fades.
  const bool late_night = hod < 5.0;
  const double ambient = L.night_ambient * (late_night ? 1.0 - L.late_night_dimming : 1.0);
  env.sky = sky_tint * static_cast<float>(sky_level) + night_glow * static_cast<float>(ambient);
  // Ground bounce: a fifth of what falls on the ground.
  env.bounce = (env.sun * static_cast<float>(sin_e) + env.sky) * 0.2f;
  // Background sky radiance: brighter at the horizon by day, glow near it at night.
  env.sky_zenith = Rgb(0.25f, 0.45f, 1.0f) * static_cast<float>(sky_level * 1.3) +
                   Rgb(0.5f, 0.5f, 0.7f) * static_cast<float>(ambient * 0.6);
  env.sky_horizon =
      Lerp(Rgb(0.75f, 0.82f, 1.0f), Rgb(1.0f, 0.6f, 0.35f), twilight * (e < 6 ? 0.8 : 0)) *
          static_cast<float>(sky_level * 1.8) +
      night_glow * static_cast<float>(ambient * 3.0);
  if (cloudiness > 0) {
    const Rgb grey = Rgb(0.8f, 0.82f, 0.85f) * static_cast<float>(sky_level * 1.6);
    env.sky_zenith = Lerp(env.sky_zenith, grey, cloudiness);
    env.sky_horizon = Lerp(env.sky_horizon, grey, cloudiness);
  }
  env.fog_colour = env.sky_horizon * 0.9f;
  env.fog_distance = L.fog_distance * (1.0 - 0.5 * cloudiness);

  // Street lamps come on over a degree of sun elevation; headlights below their threshold.
  env.lamp_level = std::clamp((L.lamp_on_elevation_deg - e) / 1.0, 0.0, 1.0) *
                   (late_night ? 1.0 - L.late_night_dimming : 1.0);
  env.headlights = e < L.headlight_on_elevation_deg;
  // Lit windows: all evening, fewer after midnight, few by dawn; none by day.
  if (e < 2.0) {
    double f;
    if (hod >= 16 || hod < 0.5)
      f = 1.0;
    else if (hod < 5.0)
      f = 0.35;
    else
      f = 0.6;
    env.window_lit_fraction = L.window_lit_fraction * f * std::clamp((2.0 - e) / 4.0, 0.0, 1.0);
  }
  return env;
}

}  // namespace noctua::synth
