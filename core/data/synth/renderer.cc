#include "core/data/synth/renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/data/synth/random.h"

namespace noctua::synth {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kShadowBias = 2e-3;  // metres off the surface for shadow rays

inline double Clamp01(double v) { return v < 0 ? 0 : (v > 1 ? 1 : v); }

Rgb Lerp(const Rgb& a, const Rgb& b, double t) {
  const float f = static_cast<float>(Clamp01(t));
  return a * (1 - f) + b * f;
}

// Texture LOD for a footprint (metres per pixel on the surface) and texels per metre.
inline double Lod(double footprint, double texels_per_metre) {
  const double texels = footprint * texels_per_metre;
  return texels > 1.0 ? std::log2(texels) : 0.0;
}

}  // namespace

// Per-frame values shared by all pixels of one RenderRows call.
struct Renderer::Context {
  const Environment* env;
  Eigen::Vector3d camera_origin;
  Eigen::Vector3d headlight[2];
  Eigen::Matrix3d R_world_vehicle;
  double headlight_intensity;
  double spread;                   // radians, horizontal beam width
  mutable std::vector<int> lamps;  // scratch
};

Renderer::Renderer(const World& world, const SynthOptions& options,
                   const StereoCalibration& calibration, int width, int height, const SE3& T_sv)
    : world_(world),
      options_(options),
      calib_(calibration),
      width_(width),
      height_(height),
      T_vs_(T_sv.Inverse()) {
  const std::vector<double>& c = options.lighting.lamp_colour;
  lamp_colour_ = Rgb(static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]));
}

SE3 Renderer::CameraPose(const SE3& T_world_vehicle, Eye eye) const {
  const SE3 left = T_world_vehicle * T_vs_;
  if (eye == Eye::kLeft) return left;
  // The right camera sits `baseline` along the left camera's x axis (u_R = u_L - fu b / z).
  return left * SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(calib_.baseline, 0, 0));
}

bool Renderer::LampFailed(const Eigen::Vector3d& p, const Environment& env) const {
  // Keyed by position (the lamp and its head share x, y): most failures last, a few vary.
  const uint64_t kx = static_cast<uint64_t>(std::llround(p.x() * 100.0));
  const uint64_t ky = static_cast<uint64_t>(std::llround(p.y() * 100.0));
  const double rate = options_.lighting.lamp_failure_rate;
  return HashUniform(world_.seed(), 0x6c616d70, kx, ky) < 0.7 * rate ||
         HashUniform(env.run_seed, 0x6c616d70, kx, ky) < 0.3 * rate;
}

Rgb Renderer::SkyRadiance(const Eigen::Vector3d& dir, const Environment& env) const {
  const Eigen::Vector3d d = dir.normalized();
  const double up = std::max(0.0, d.z());
  Rgb sky = Lerp(env.sky_horizon, env.sky_zenith, std::sqrt(up));
  const double cos_sun = d.dot(env.sun_dir);
  if (env.sun.r > 0) {
    const double angle = std::acos(std::clamp(cos_sun, -1.0, 1.0));
    if (angle < 0.0047) sky += env.sun * 3000.0f;  // the disc
    sky += env.sun * static_cast<float>(0.6 * std::exp(-angle / 0.08) * (1 - env.cloudiness));
  }
  return sky;
}

Rgb Renderer::GroundAlbedo(const Hit& hit, double footprint) const {
  const TextureLibrary& tex = world_.textures();
  const GroundStyle& g = world_.ground();
  const double x = hit.point.x(), y = hit.point.y();
  const RoadCoordinates rc = world_.scene().route().Locate(x, y);
  const uint64_t seed = world_.seed();
  const double half = options_.route.road_half_width, walk = options_.route.sidewalk_width;
  auto sample = [&](int id, double u_m, double v_m, double metres) {
    const Texture& t = tex.texture(id);
    return t.Sample(u_m / metres, v_m / metres, Lod(footprint, t.width() / metres));
  };
  if (rc.near) {
    const Stretch& st = world_.StretchAt(rc.s);
    const int side = rc.d >= 0 ? 0 : 1;
    const double ad = std::abs(rc.d);
    if (ad < half) {
      const size_t k = static_cast<size_t>(&st - world_.stretches().data()) % g.asphalt.size();
      Rgb a = sample(g.asphalt[k], x, y, g.asphalt_metres);
      // Aggregate from the gravel photograph, stains at several scales, cracks, patches.
      const Rgb grit = sample(g.gravel, y, x, 2.2);
      const float grit_mean = std::max(1e-3f, tex.texture(g.gravel).mean().Luminance());
      a = a * static_cast<float>(0.45 + 1.4 * grit.Luminance() / grit_mean * 0.5);
      const double stain = FractalNoise2(x * 0.12, y * 0.12, seed ^ 0x5151, 3);
      const double blotch = FractalNoise2(x * 1.3, y * 1.3, seed ^ 0x5252, 2);
      const double patch = ValueNoise2(x * 0.05, y * 0.05, seed ^ 0x7272);
      a = a * static_cast<float>((0.7 + 0.6 * stain) * (0.7 + 0.6 * blotch));
      if (patch > 0.72) a = a * 0.7f;  // repaired patches
      const double crack = std::abs(ValueNoise2(x * 0.45, y * 0.45, seed ^ 0x6363) - 0.5);
      if (crack < 0.012) a = a * static_cast<float>(0.35 + 25 * crack);
      // Markings: dashed centre line (white, or double yellow on some stretches), edge lines.
      const bool yellow = HashUniform(seed, 0x79656c, static_cast<uint64_t>(st.s0)) < 0.35;
      const double wear = 0.55 + 0.45 * ValueNoise2(x * 3.0, y * 3.0, seed ^ 0x1234);
      const Rgb white(0.62f, 0.62f, 0.6f), amber(0.55f, 0.38f, 0.05f);
      bool paint = false;
      Rgb paint_colour = white;
      if (yellow) {
        paint = std::abs(ad - 0.12) < 0.055;
        paint_colour = amber;
      } else {
        paint = ad < 0.07 && std::fmod(rc.s, 9.0) < 4.0;
      }
      if (std::abs(ad - (half - 0.3)) < 0.06) {
        paint = true;
        paint_colour = white;
      }
      if (paint) a = Lerp(a, paint_colour, wear);
      return a;
    }
    if (ad < half + walk) {
      const int id = st.sidewalk_texture[side];
      Rgb a = sample(id, rc.s, rc.d, g.paving_metres);
      if (tex.is_grey(id)) a = a * Rgb(0.42f, 0.4f, 0.37f);
      return a * static_cast<float>(0.8 + 0.4 * ValueNoise2(x * 0.3, y * 0.3, seed ^ 0x99));
    }
    const int id = st.verge_texture[side];
    Rgb a = sample(id, x, y, g.verge_metres) * st.verge_tint[side];
    const double n = FractalNoise2(x * 0.07, y * 0.07, seed ^ 0x4242, 3);
    if (n > 0.62) {
      const Rgb soil = sample(g.soil, x, y, 3.0);
      a = Lerp(a, soil, (n - 0.62) * 8);
    }
    return a;
  }
  // Far from the road: grass and bare soil in patches.
  const double n = FractalNoise2(x * 0.04, y * 0.04, seed ^ 0x6161, 3);
  const Rgb grass =
      sample(g.grass, x, y, 3.0) * (tex.is_grey(g.grass) ? Rgb(0.2f, 0.32f, 0.09f) : Rgb(1, 1, 1));
  if (n < 0.55) return grass;
  return Lerp(grass, sample(g.soil, x, y, 4.0), (n - 0.55) * 5);
}

Rgb Renderer::MaterialAlbedo(const Material& m, const Hit& hit, double footprint,
                             const Context& ctx, Rgb* emission, float* gloss) const {
  const Environment& env = *ctx.env;
  *gloss = m.gloss;
  Rgb albedo = m.tint;
  if (m.texture >= 0) {
    const Texture& t = world_.textures().texture(m.texture);
    const double u = (hit.face_u + m.offset_u) / m.metres_u;
    const double v = 1.0 - (hit.face_v + m.offset_v) / m.metres_v;
    albedo = t.Sample(u, v, Lod(footprint, t.width() / m.metres_u)) * m.tint;
  }
  if (m.lamp_head && env.lamp_level > 0 && hit.normal.z() < -0.5) {
    const Primitive& p = world_.scene().primitives()[static_cast<size_t>(hit.primitive)];
    if (!LampFailed(p.centre, env)) {
      *emission += lamp_colour_ *
                   static_cast<float>(env.lamp_level * 40.0 * options_.lighting.lamp_intensity);
    }
  }
  const bool vertical = std::abs(hit.normal.z()) < 0.3;
  if (m.windows && vertical && hit.face < 4) {
    const WindowGrid& g = m.grid;
    const double fv = hit.face_v - g.first_sill;
    if (fv > 0) {
      const double col = std::floor(hit.face_u / g.spacing_u);
      const double row = std::floor(fv / g.spacing_v);
      const double cu = hit.face_u - col * g.spacing_u - 0.5 * (g.spacing_u - g.width);
      const double cv = fv - row * g.spacing_v;
      if (cu > 0 && cu < g.width && cv < g.height) {
        const double border = 0.07;
        if (cu < border || cu > g.width - border || cv < border || cv > g.height - border ||
            std::abs(cu - g.width / 2) < border / 2) {
          albedo = g.frame_colour;
        } else {
          // Glass: dark, glossy; lit from inside at night.
          albedo = Rgb(0.03f, 0.035f, 0.04f);
          *gloss = 0.85f;
          const uint64_t key = HashU64(hit.primitive, static_cast<uint64_t>(col + 4096),
                                       static_cast<uint64_t>(row), static_cast<uint64_t>(hit.face));
          const int64_t night = static_cast<int64_t>(std::floor((env.hour + 12.0) / 24.0));
          if (env.window_lit_fraction > 0 &&
              HashUniform(key, static_cast<uint64_t>(night)) < env.window_lit_fraction) {
            const double warm = HashUniform(key, 1);
            const Rgb colour = warm < 0.7 ? Rgb(1.0f, 0.72f, 0.42f) : Rgb(0.75f, 0.85f, 1.0f);
            const double curtain = 0.35 + 0.65 * HashUniform(key, 2);
            // A little structure inside (lamp, furniture): brighter towards the top.
            const double inside =
                0.6 + 0.4 * (cv / g.height) + 0.25 * ValueNoise2(cu * 4, cv * 4, key);
            *emission +=
                colour * static_cast<float>(options_.lighting.window_radiance * curtain * inside);
          }
        }
      }
    }
  }
  return albedo;
}

Rgb Renderer::Shade(const Ray& ray, const Hit& hit, const Context& ctx) const {
  const Environment& env = *ctx.env;
  const Scene& scene = world_.scene();
  const double dir_len = ray.dir.norm();
  const double distance = hit.t * dir_len;
  const Eigen::Vector3d view = -ray.dir / dir_len;  // towards the camera
  const Eigen::Vector3d& n = hit.normal;
  const double cos_view = std::max(0.08, std::abs(n.dot(view)));
  // Pixel footprint on the surface: the geometric mean of its two axes.
  const double footprint = distance / calib_.fu / std::sqrt(cos_view);

  Rgb emission;
  float gloss = 0;
  Rgb albedo;
  bool reflector = false;
  if (hit.material < 0) {
    albedo = GroundAlbedo(hit, footprint);
  } else {
    const Material& m = scene.materials()[static_cast<size_t>(hit.material)];
    albedo = MaterialAlbedo(m, hit, footprint, ctx, &emission, &gloss);
    reflector = m.headlamp_reflector;
  }

  const Eigen::Vector3d origin = hit.point + kShadowBias * n;
  Rgb diffuse;   // irradiance
  Rgb specular;  // reflected radiance from the highlights
  auto highlight = [&](const Eigen::Vector3d& l, const Rgb& irradiance) {
    if (gloss <= 0) return;
    const Eigen::Vector3d h = (l + view).normalized();
    const double nh = std::max(0.0, n.dot(h));
    specular += irradiance * static_cast<float>(gloss * 6.0 * std::pow(nh, 80.0));
  };

  // Sun, with a cast shadow.
  if (env.sun.r > 0) {
    const double nl = n.dot(env.sun_dir);
    if (nl > 0 && !scene.Occluded(Ray(origin, env.sun_dir), 0.0, 1e4)) {
      const Rgb e = env.sun * static_cast<float>(nl);
      diffuse += e;
      highlight(env.sun_dir, e);
    }
  }
  // Sky and ground bounce.
  diffuse += env.sky * static_cast<float>(0.5 + 0.5 * n.z());
  diffuse += env.bounce * static_cast<float>(0.5 - 0.5 * n.z());

  // Street lamps near the point: 1/r^2, a downward batwing lobe, shadow rays.
  if (env.lamp_level > 0) {
    scene.LampsNear(hit.point.x(), hit.point.y(), &ctx.lamps);
    const float level = static_cast<float>(env.lamp_level * options_.lighting.lamp_intensity);
    for (int li : ctx.lamps) {
      const StreetLamp& lamp = scene.lamps()[static_cast<size_t>(li)];
      const Eigen::Vector3d to = lamp.position - hit.point;
      const double r2 = to.squaredNorm();
      if (r2 > scene.lamp_range() * scene.lamp_range()) continue;
      const double r = std::sqrt(r2);
      const Eigen::Vector3d l = to / r;
      const double nl = n.dot(l);
      if (nl <= 0) continue;
      const double down = l.z();  // cosine from the nadir, seen from the lamp
      if (down <= 0.02) continue;
      const double lobe = std::pow(down, 0.35) * std::min(1.0, (down - 0.02) * 8.0);
      const double e = level * lobe * nl / std::max(r2, 0.25);
      if (e < 1e-9) continue;
      if (LampFailed(lamp.position, env)) continue;
      if (scene.Occluded(Ray(origin, to), 0.0, 0.999)) continue;
      const Rgb irr = lamp_colour_ * static_cast<float>(e);
      diffuse += irr;
      highlight(l, irr);
    }
  }
  // Headlights: a low beam with a sharp upper cut-off, aimed a few degrees down.
  if (env.headlights) {
    for (const Eigen::Vector3d& hp : ctx.headlight) {
      const Eigen::Vector3d to = hp - hit.point;
      const double r2 = to.squaredNorm();
      const double r = std::sqrt(r2);
      const Eigen::Vector3d l = to / r;
      const double nl = n.dot(l);
      if (nl <= 0) continue;
      // Direction from the lamp to the point, in the vehicle frame.
      const Eigen::Vector3d b = ctx.R_world_vehicle.transpose() * (-l);
      if (b.x() <= 0.05) continue;
      const double horizontal = std::atan2(b.y(), b.x());
      const double vertical = std::atan2(b.z(), std::hypot(b.x(), b.y()));
      const double h_profile = std::exp(-std::pow(horizontal / ctx.spread, 2.0));
      // Above the cut-off only a little stray light escapes.
      const double cutoff = vertical < -0.5 * kDeg
                                ? 1.0
                                : 0.06 + 0.94 * std::exp(-(vertical + 0.5 * kDeg) / (0.6 * kDeg));
      const double v_profile = std::exp(-std::pow((vertical + 3.5 * kDeg) / (7.0 * kDeg), 2.0));
      double e = ctx.headlight_intensity * h_profile * v_profile * cutoff * nl / std::max(r2, 0.25);
      if (reflector) e *= 8.0;  // retro-reflection back towards the vehicle
      if (e < 1e-9) continue;
      if (scene.Occluded(Ray(origin, to), 0.0, 0.999)) continue;
      const Rgb irr = Rgb(1.0f, 0.97f, 0.9f) * static_cast<float>(e);
      diffuse += irr;
      highlight(l, irr);
    }
  }

  Rgb radiance = albedo * diffuse + specular + emission;
  if (gloss >= 0.8f) {
    // Glass mirrors the sky a little (Fresnel at grazing angles more).
    const Eigen::Vector3d refl = ray.dir / dir_len - 2.0 * n.dot(ray.dir / dir_len) * n;
    const double fresnel = 0.04 + 0.5 * std::pow(1.0 - cos_view, 5.0);
    if (refl.z() > 0) radiance += SkyRadiance(refl, env) * static_cast<float>(fresnel * 0.8);
  }
  // Haze by day.
  const double haze = 1.0 - std::exp(-distance / env.fog_distance);
  return Lerp(radiance, env.fog_colour, haze);
}

void Renderer::RenderRows(const SE3& T_world_vehicle, const Environment& env, Eye eye, int y0,
                          int y1, RadianceImage* radiance, FloatImage* depth) const {
  const SE3 T_wc = CameraPose(T_world_vehicle, eye);
  Context ctx;
  ctx.env = &env;
  ctx.camera_origin = T_wc.translation();
  ctx.R_world_vehicle = T_world_vehicle.rotation();
  ctx.headlight[0] = T_world_vehicle * Eigen::Vector3d(kHeadlightX, kHeadlightY, kHeadlightZ);
  ctx.headlight[1] = T_world_vehicle * Eigen::Vector3d(kHeadlightX, -kHeadlightY, kHeadlightZ);
  ctx.headlight_intensity = options_.lighting.headlight_intensity;
  ctx.spread = options_.lighting.headlight_spread_deg * kDeg;
  ctx.lamps.reserve(16);
  const Eigen::Matrix3d& R = T_wc.rotation();
  const double inf = std::numeric_limits<double>::infinity();
  for (int y = y0; y < y1; ++y) {
    for (int x = 0; x < width_; ++x) {
      const Eigen::Vector3d dc((x - calib_.cu) / calib_.fu, (y - calib_.cv) / calib_.fv, 1.0);
      const Ray ray(ctx.camera_origin, R * dc);
      Hit hit;
      if (world_.scene().Intersect(ray, 1e-4, inf, &hit)) {
        radiance->at(x, y) = Shade(ray, hit, ctx);
        depth->at(x, y) = static_cast<float>(hit.t);
      } else {
        radiance->at(x, y) = SkyRadiance(ray.dir, env);
        depth->at(x, y) = std::numeric_limits<float>::infinity();
      }
    }
  }
}

bool Renderer::CastPixel(const SE3& T_world_camera, double u, double v, Eigen::Vector3d* point,
                         double* depth) const {
  const Eigen::Vector3d dc((u - calib_.cu) / calib_.fu, (v - calib_.cv) / calib_.fv, 1.0);
  const Ray ray(T_world_camera.translation(), T_world_camera.rotation() * dc);
  Hit hit;
  if (!world_.scene().Intersect(ray, 1e-4, std::numeric_limits<double>::infinity(), &hit)) {
    return false;
  }
  *point = hit.point;
  if (depth) *depth = hit.t;
  return true;
}

}  // namespace noctua::synth
