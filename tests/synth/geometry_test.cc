// Exact geometry: primitive intersections against closed forms, the BVH against brute force,
// the route's shape and ground map against direct computation, the sun against known values.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "core/data/synth/environment.h"
#include "core/data/synth/random.h"
#include "core/data/synth/route.h"
#include "core/data/synth/scene.h"
#include "core/data/synth/texture.h"

namespace noctua::synth {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Route ShortRoute(uint64_t seed = 3) {
  SynthRouteOptions o;
  o.straight_min = 20;
  o.straight_max = 40;
  return Route::Build(o, 150.0, seed);
}

Primitive MakeBox(Eigen::Vector3d c, Eigen::Vector3d half, double yaw) {
  Primitive p;
  p.type = PrimitiveType::kBox;
  p.centre = c;
  p.half = half;
  p.yaw = yaw;
  return p;
}

TEST(SynthGeometry, BoxCylinderEllipsoidHitsMatchClosedForms) {
  Scene scene(ShortRoute());
  scene.AddMaterial(Material());
  // A box 2 x 4 x 6 at (10, 0, 3) turned 90 deg: along world x it is 4 deep.
  scene.Add(MakeBox({10, 0, 3}, {1, 2, 3}, M_PI / 2));
  Primitive cyl;
  cyl.type = PrimitiveType::kCylinder;
  cyl.centre = {0, 20, 2};
  cyl.half = {0.5, 0.5, 2};
  scene.Add(cyl);
  Primitive ell;
  ell.type = PrimitiveType::kEllipsoid;
  ell.centre = {-30, 0, 5};
  ell.half = {3, 2, 1};
  scene.Add(ell);
  scene.Finalize(40);
  Hit h;
  // Up-going rays so that the ground cannot answer.
  ASSERT_TRUE(scene.Intersect(Ray({0, 0, 3}, {1, 0, 1e-9}), 1e-6, kInf, &h));
  EXPECT_NEAR(h.t, 10 - 2, 1e-9);
  EXPECT_NEAR(h.normal.x(), -1, 1e-9);
  ASSERT_TRUE(scene.Intersect(Ray({0, 0, 1}, {0, 1, 1e-9}), 1e-6, kInf, &h));
  EXPECT_NEAR(h.t, 20 - 0.5, 1e-9);
  EXPECT_NEAR(h.normal.y(), -1, 1e-9);
  // From straight above the cylinder: its cap at z = 4.
  ASSERT_TRUE(scene.Intersect(Ray({0.2, 20.1, 10}, {0, 0, -1}), 1e-6, kInf, &h));
  EXPECT_NEAR(h.t, 6, 1e-9);
  EXPECT_EQ(h.face, 7);
  // The ellipsoid along x (radius 3) and along z (radius 1).
  ASSERT_TRUE(scene.Intersect(Ray({0, 0, 5}, {-1, 0, 1e-12}), 1e-6, kInf, &h));
  EXPECT_NEAR(h.t, 30 - 3, 1e-9);
  ASSERT_TRUE(scene.Intersect(Ray({-30, 0, 20}, {0, 0, -2}), 1e-6, kInf, &h));
  EXPECT_NEAR(h.t * 2, 20 - 6, 1e-9);
  // Down-going rays that miss everything land on the ground plane z = 0.
  ASSERT_TRUE(scene.Intersect(Ray({50, 50, 2}, {1, 1, -0.5}), 1e-6, kInf, &h));
  EXPECT_EQ(h.material, -1);
  EXPECT_NEAR(h.point.z(), 0, 1e-12);
  EXPECT_NEAR(h.t, 4, 1e-12);
}

TEST(SynthGeometry, BvhClosestHitEqualsBruteForce) {
  const Route route = ShortRoute();
  Rng rng(11);
  std::vector<Primitive> prims;
  for (int i = 0; i < 300; ++i) {
    Primitive p;
    p.type = static_cast<PrimitiveType>(rng.UniformInt(0, 2));
    p.centre = {rng.Uniform(-60, 60), rng.Uniform(-60, 60), rng.Uniform(0, 8)};
    p.half = {rng.Uniform(0.2, 3), rng.Uniform(0.2, 3), rng.Uniform(0.2, 3)};
    if (p.type == PrimitiveType::kCylinder) p.half.y() = p.half.x();
    p.yaw = rng.Uniform(-M_PI, M_PI);
    prims.push_back(p);
  }
  Scene all(route);
  all.AddMaterial(Material());
  for (const Primitive& p : prims) all.Add(p);
  all.Finalize(40);
  // One scene per primitive: the brute-force answer is the nearest of their hits.
  std::vector<std::unique_ptr<Scene>> singles;
  for (const Primitive& p : prims) {
    singles.push_back(std::make_unique<Scene>(route));
    singles.back()->AddMaterial(Material());
    singles.back()->Add(p);
    singles.back()->Finalize(40);
  }
  int hits = 0;
  for (int r = 0; r < 400; ++r) {
    const Eigen::Vector3d o(rng.Uniform(-70, 70), rng.Uniform(-70, 70), rng.Uniform(0.5, 6));
    Eigen::Vector3d d(rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(0.001, 0.3));
    const Ray ray(o, d);
    Hit h;
    const bool found = all.Intersect(ray, 1e-6, kInf, &h);
    double best = kInf;
    for (const auto& s : singles) {
      Hit hs;
      if (s->Intersect(ray, 1e-6, kInf, &hs)) best = std::min(best, hs.t);
    }
    ASSERT_EQ(found, std::isfinite(best)) << "ray " << r;
    if (found) {
      ++hits;
      EXPECT_NEAR(h.t, best, 1e-9 * (1 + best));
      EXPECT_EQ(all.Occluded(ray, 1e-6, best * 1.001), true);
      EXPECT_EQ(all.Occluded(ray, 1e-6, best * 0.999), false);
    }
  }
  EXPECT_GT(hits, 40);
}

TEST(SynthGeometry, RouteStaysInItsHeadingBandAndNeverComesBack) {
  SynthRouteOptions o;
  // The road map is not under test here; a 2 m map radius keeps its rasterisation cheap
  // (the default 40 m costs minutes under the sanitizers).
  const Route route = Route::Build(o, 1200.0, 5, /*map_radius=*/2.0);
  ASSERT_GE(route.length(), 1200.0 - Route::kStep);
  double lo = 1e9, hi = -1e9;
  for (double s = 0; s <= route.length(); s += 1.0) {
    const double h = route.At(s).heading;
    lo = std::min(lo, h);
    hi = std::max(hi, h);
    // Consecutive points are one step apart along the heading.
    const Eigen::Vector2d a = route.At(s).position, b = route.At(s + Route::kStep).position;
    if (s + Route::kStep <= route.length()) {
      EXPECT_NEAR((b - a).norm(), Route::kStep, 1e-3);
    }
  }
  EXPECT_LE(hi - lo, M_PI / 2 + 2 * o.bend_amplitude_deg * M_PI / 180 + 1e-6);
  // Points far apart along the route are far apart in space: no loops.
  for (double s1 = 0; s1 < route.length(); s1 += 10) {
    for (double s2 = s1 + 100; s2 < route.length(); s2 += 10) {
      EXPECT_GT((route.At(s1).position - route.At(s2).position).norm(), 50.0);
    }
  }
}

TEST(SynthGeometry, GroundMapMatchesNearestCentreLinePoint) {
  const Route route = ShortRoute(9);
  Rng rng(4);
  int checked = 0;
  for (int i = 0; i < 300; ++i) {
    const double s_true = rng.Uniform(20, route.length() - 20);
    const double d_true = rng.Uniform(-12, 12);
    const RoutePoint p = route.At(s_true);
    const Eigen::Vector2d q = p.position + d_true * p.Left();
    // Brute force over a fine sampling of the centre line.
    double best = 1e9, best_s = 0;
    for (double s = 0; s <= route.length(); s += 0.02) {
      const double dist = (route.At(s).position - q).norm();
      if (dist < best) {
        best = dist;
        best_s = s;
      }
    }
    const RoadCoordinates rc = route.Locate(q.x(), q.y());
    ASSERT_TRUE(rc.near);
    EXPECT_NEAR(std::abs(rc.d), best, 0.03);
    if (best > 0.5) {
      EXPECT_EQ(rc.d > 0, d_true > 0);
    }
    // Arclength is ambiguous across the inner side of corners; compare where unique.
    if (std::abs(best - std::abs(d_true)) < 0.02) {
      EXPECT_NEAR(rc.s, best_s, 0.15);
      ++checked;
    }
  }
  EXPECT_GT(checked, 200);
  EXPECT_FALSE(route.Locate(1e6, 1e6).near);
}

TEST(SynthGeometry, SunPositionMatchesKnownValues) {
  double e, az;
  // Near an equinox at solar noon the sun stands 90 - latitude high, due south.
  SunPosition(43.78, 80, 12.0, &e, &az);
  EXPECT_NEAR(e, 90 - 43.78, 1.0);
  EXPECT_NEAR(az, 180, 1e-6);
  // At the June solstice noon: 90 - lat + 23.44.
  SunPosition(43.78, 172, 12.0, &e, &az);
  EXPECT_NEAR(e, 90 - 43.78 + 23.44, 0.3);
  // Morning sun in the east, evening in the west; midnight far below.
  SunPosition(43.78, 172, 8.0, &e, &az);
  EXPECT_GT(az, 45);
  EXPECT_LT(az, 135);
  SunPosition(43.78, 172, 16.0, &e, &az);
  EXPECT_GT(az, 225);
  EXPECT_LT(az, 315);
  SunPosition(43.78, 172, 0.0, &e, &az);
  EXPECT_NEAR(e, -(90 - 43.78 - 23.44), 0.3);
}

TEST(SynthGeometry, TextureMipsKeepTheMeanAndSrgbRoundTrips) {
  for (int v = 0; v < 256; ++v) {
    EXPECT_EQ(std::lround(255 * LinearToSrgb(SrgbToLinear(v / 255.0f))), v);
  }
  Image img(64, 32, 3);
  Rng rng(1);
  for (size_t i = 0; i < img.size_bytes(); ++i)
    img.data()[i] = static_cast<uint8_t>(rng.UniformInt(0, 255));
  const Texture t(img, WrapMode::kRepeat, "noise");
  EXPECT_EQ(t.num_levels(), 7);  // 64x32 .. 1x1
  // The coarsest level is the mean colour (to 8-bit precision in sRGB).
  const Rgb coarse = t.Sample(0.3, 0.7, 100);
  EXPECT_NEAR(coarse.r, t.mean().r, 0.01);
  EXPECT_NEAR(coarse.g, t.mean().g, 0.01);
  // Level 0 at a texel centre is that texel.
  const Rgb texel = t.Sample((5 + 0.5) / 64.0, (3 + 0.5) / 32.0, 0);
  EXPECT_NEAR(texel.r, SrgbToLinear(img.at(5, 3, 0) / 255.0f), 1e-5);
  // Repeat wraps by whole textures.
  const Rgb wrapped = t.Sample((5 + 0.5) / 64.0 + 3, (3 + 0.5) / 32.0 - 2, 0);
  EXPECT_NEAR(wrapped.b, texel.b, 1e-5);
}

TEST(SynthGeometry, HashedDrawsAreUniformAndNormal) {
  double sum = 0, sq = 0, usum = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double z = HashNormal(9, static_cast<uint64_t>(i));
    sum += z;
    sq += z * z;
    usum += HashUniform(10, static_cast<uint64_t>(i));
  }
  EXPECT_NEAR(sum / n, 0, 0.01);
  EXPECT_NEAR(sq / n, 1, 0.02);
  EXPECT_NEAR(usum / n, 0.5, 0.005);
}

}  // namespace
}  // namespace noctua::synth
