// The ray caster: one primary ray through each pixel centre of a rectified stereo camera
// mounted on the vehicle (p_s = T_sv p_v), exact hits against the scene, and shading in linear
// radiance: textured Lambertian surfaces with a Blinn-Phong gloss, the sun with cast shadows,
// sky and ground bounce light, street lamps and the vehicle's low-beam headlights (each with
// shadow rays and 1/r^2 fall-off), lit windows, glowing lamp heads, retro-reflective signs,
// haze. The depth image holds the camera-frame z of each pixel's hit (+inf for the sky).
//
// Pixel convention (stereo_camera.h): (0, 0) is the centre of the top-left pixel; the ray of
// pixel (u, v) has camera-frame direction ((u - cu) / fu, (v - cv) / fv, 1), so its ray
// parameter at the hit is the depth z.
// Thread-safety: immutable after construction; RenderRows may run concurrently (each call
// writes only its rows).
#ifndef NOCTUA_CORE_DATA_SYNTH_RENDERER_H_
#define NOCTUA_CORE_DATA_SYNTH_RENDERER_H_

#include <vector>

#include "core/data/image.h"
#include "core/data/synth/environment.h"
#include "core/data/synth/world.h"
#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"

namespace noctua::synth {

// A linear-radiance image.
struct RadianceImage {
  int width = 0, height = 0;
  std::vector<Rgb> pixels;
  RadianceImage() = default;
  RadianceImage(int w, int h) : width(w), height(h), pixels(static_cast<size_t>(w) * h) {}
  Rgb& at(int x, int y) { return pixels[static_cast<size_t>(y) * width + x]; }
  const Rgb& at(int x, int y) const { return pixels[static_cast<size_t>(y) * width + x]; }
};

// Left or right camera of the rig.
enum class Eye { kLeft, kRight };

// The vehicle's two low-beam headlights, in the vehicle frame (x forward, y left, z up).
inline constexpr double kHeadlightX = 0.9, kHeadlightY = 0.55, kHeadlightZ = 0.6;

class Renderer {
 public:
  // `calibration` is for images of width x height (already scaled); T_sv the mounting.
  Renderer(const World& world, const SynthOptions& options, const StereoCalibration& calibration,
           int width, int height, const SE3& T_sv);

  int width() const { return width_; }
  int height() const { return height_; }
  const StereoCalibration& calibration() const { return calib_; }

  // T_world_camera of the left or right camera for a vehicle pose.
  SE3 CameraPose(const SE3& T_world_vehicle, Eye eye) const;

  // Renders rows [y0, y1) of the camera `eye` into radiance and depth (both width x height).
  void RenderRows(const SE3& T_world_vehicle, const Environment& env, Eye eye, int y0, int y1,
                  RadianceImage* radiance, FloatImage* depth) const;

  // The scene point hit by pixel (u, v) of a camera at T_world_camera (world frame); false for
  // the sky. `depth` (optional) receives its camera-frame z.
  bool CastPixel(const SE3& T_world_camera, double u, double v, Eigen::Vector3d* point,
                 double* depth = nullptr) const;

 private:
  struct Context;
  Rgb Shade(const Ray& ray, const Hit& hit, const Context& ctx) const;
  Rgb SkyRadiance(const Eigen::Vector3d& dir, const Environment& env) const;
  Rgb GroundAlbedo(const Hit& hit, double footprint) const;
  Rgb MaterialAlbedo(const Material& m, const Hit& hit, double footprint, const Context& ctx,
                     Rgb* emission, float* gloss) const;
  bool LampFailed(const Eigen::Vector3d& p, const Environment& env) const;

  const World& world_;
  SynthOptions options_;
  StereoCalibration calib_;
  int width_, height_;
  SE3 T_vs_;  // camera (left) to vehicle
  Rgb lamp_colour_;
};

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_RENDERER_H_
