// Appearance by time of day: day brighter than night, the exposure running out at night with
// noise amplified, cast shadows by day, headlights and street lamps at night.
#include <gtest/gtest.h>

#include <cmath>

#include "core/data/synth/random.h"
#include "core/data/synth/synthesizer.h"
#include "tests/synth/synth_test_util.h"

namespace noctua::synth {
namespace {

double MeanGrey(const Image& img) {
  double s = 0;
  for (size_t i = 0; i < img.size_bytes(); ++i) s += img.data()[i];
  return s / static_cast<double>(img.size_bytes());
}

// Standard deviation of the difference of two images (noise only, the scene is the same).
double NoiseOfDifference(const Image& a, const Image& b) {
  double s = 0, sq = 0;
  for (size_t i = 0; i < a.size_bytes(); ++i) {
    const double d = static_cast<double>(a.data()[i]) - b.data()[i];
    s += d;
    sq += d * d;
  }
  const double n = static_cast<double>(a.size_bytes());
  return std::sqrt(std::max(0.0, sq / n - (s / n) * (s / n)));
}

TEST(SynthAppearance, DayIsBrighterThanNightAndNightIsNoisier) {
  auto s = MakeSynth(TinyOptions(3, 6));
  ASSERT_TRUE(s);
  const RunPlan& day = s->runs()[1];
  const RunPlan& night = s->runs()[2];
  ASSERT_GT(MakeEnvironment(s->options(), day.frames[3].hour, 0, 0).sun_elevation_deg, 30);
  ASSERT_LT(MakeEnvironment(s->options(), night.frames[3].hour, 0, 0).sun_elevation_deg, -20);
  const StereoFrame d = s->RenderFrame(1, 3);
  const StereoFrame n = s->RenderFrame(2, 3);
  EXPECT_GT(MeanGrey(d.left), 2.0 * MeanGrey(n.left));
  // The auto exposure ran out of time and gain at night, not by day.
  EXPECT_NEAR(n.exposure.time_s, s->options().sensor.max_exposure_s, 1e-12);
  EXPECT_GT(n.exposure.gain, 4.0);
  EXPECT_LT(d.exposure.time_s, 0.01);
  EXPECT_NEAR(d.exposure.gain, 1.0, 1e-12);
  // Same pose and light, other noise: the difference is noise alone, larger at night.
  const Keyframe& kd = day.frames[3];
  const Keyframe& kn = night.frames[3];
  const StereoFrame d2 = s->RenderAt(kd.T_world_vehicle, kd.hour, day.cloudiness, day.seed, 999);
  const StereoFrame n2 =
      s->RenderAt(kn.T_world_vehicle, kn.hour, night.cloudiness, night.seed, 999);
  const double noise_day = NoiseOfDifference(d.left, d2.left);
  const double noise_night = NoiseOfDifference(n.left, n2.left);
  EXPECT_GT(noise_day, 0.0);
  // Relative to the signal, night noise is several times day noise.
  EXPECT_GT(noise_night / MeanGrey(n.left), 3.0 * noise_day / MeanGrey(d.left));
}

TEST(SynthAppearance, SunlitGroundIsBrighterThanGroundInCastShadow) {
  SynthOptions o = TinyOptions(1, 30);
  o.schedule.max_cloudiness = 0;
  o.schedule.teach_hour = 16.5;  // a lower sun: long shadows
  auto s = MakeSynth(o);
  ASSERT_TRUE(s);
  const Renderer& r = s->renderer();
  const Scene& scene = s->world().scene();
  double lit = 0, shade = 0;
  int n_lit = 0, n_shade = 0;
  for (int f = 0; f < 30; f += 3) {
    const Keyframe& k = s->runs()[0].frames[static_cast<size_t>(f)];
    const Environment env = MakeEnvironment(o, k.hour, 0, 1);
    RadianceImage rad(o.width, o.height);
    FloatImage depth(o.width, o.height);
    r.RenderRows(k.T_world_vehicle, env, Eye::kLeft, 0, o.height, &rad, &depth);
    const SE3 T_wc = r.CameraPose(k.T_world_vehicle, Eye::kLeft);
    for (int v = o.height / 2; v < o.height; v += 2) {
      for (int u = 0; u < o.width; u += 2) {
        Eigen::Vector3d X;
        if (!r.CastPixel(T_wc, u, v, &X) || std::abs(X.z()) > 1e-9) continue;  // ground only
        // The ground's albedo varies; compare within the road surface through its mean.
        const bool shadowed =
            scene.Occluded(Ray(X + Eigen::Vector3d(0, 0, 2e-3), env.sun_dir), 0.0, 1e4);
        const double L = rad.at(u, v).Luminance();
        if (shadowed) {
          shade += L;
          ++n_shade;
        } else {
          lit += L;
          ++n_lit;
        }
      }
    }
  }
  ASSERT_GT(n_shade, 20);
  ASSERT_GT(n_lit, 20);
  EXPECT_GT(lit / n_lit, 2.0 * shade / n_shade);
}

TEST(SynthAppearance, HeadlightsAndLampsLightTheNight) {
  SynthOptions o = TinyOptions(3, 10);
  o.lighting.headlight_intensity = 0.04;
  auto with = MakeSynth(o);
  o.lighting.headlight_intensity = 0;
  auto without = MakeSynth(o);
  ASSERT_TRUE(with && without);
  const Keyframe& k = with->runs()[2].frames[5];
  const Environment env = MakeEnvironment(with->options(), k.hour, 0, 3);
  ASSERT_TRUE(env.headlights);
  // 01:00: lamps burn, dimmed for the late night.
  ASSERT_NEAR(env.lamp_level, 1.0 - o.lighting.late_night_dimming, 1e-9);
  RadianceImage a(128, 96), b(128, 96);
  FloatImage da(128, 96), db(128, 96);
  with->renderer().RenderRows(k.T_world_vehicle, env, Eye::kLeft, 0, 96, &a, &da);
  without->renderer().RenderRows(k.T_world_vehicle, env, Eye::kLeft, 0, 96, &b, &db);
  // The road a few metres ahead is lit by the low beam (the bottom rows, right in front of
  // the bumper, lie below the beam).
  double lit = 0, dark = 0;
  for (int v = 30; v < 70; ++v) {
    for (int u = 40; u < 88; ++u) {
      lit += a.at(u, v).Luminance();
      dark += b.at(u, v).Luminance();
    }
  }
  EXPECT_GT(lit, 5 * dark);
  // Street lamps: the same night without headlights, with and without lamp light.
  SynthOptions lamps_only = o;
  lamps_only.world.unlit_fraction = 0;
  lamps_only.lighting.window_lit_fraction = 0;
  auto lamps = MakeSynth(lamps_only);
  lamps_only.lighting.lamp_intensity = 0;
  auto dark_night = MakeSynth(lamps_only);
  ASSERT_TRUE(lamps && dark_night);
  double with_lamps = 0, ambient_only = 0;
  for (int f = 0; f < 10; f += 3) {
    const Keyframe& kf = lamps->runs()[2].frames[static_cast<size_t>(f)];
    const Environment e = MakeEnvironment(lamps->options(), kf.hour, 0, 3);
    lamps->renderer().RenderRows(kf.T_world_vehicle, e, Eye::kLeft, 0, 96, &a, &da);
    dark_night->renderer().RenderRows(kf.T_world_vehicle, e, Eye::kLeft, 0, 96, &b, &db);
    for (size_t i = 0; i < a.pixels.size(); ++i) {
      with_lamps += a.pixels[i].Luminance();
      ambient_only += b.pixels[i].Luminance();
    }
  }
  EXPECT_GT(with_lamps, 3 * ambient_only);
  // Warm lamps: red exceeds blue where they light the scene.
  double red = 0, blue = 0;
  for (size_t i = 0; i < a.pixels.size(); ++i) {
    red += a.pixels[i].r - b.pixels[i].r;
    blue += a.pixels[i].b - b.pixels[i].b;
  }
  EXPECT_GT(red, 1.5 * blue);
}

}  // namespace
}  // namespace noctua::synth
