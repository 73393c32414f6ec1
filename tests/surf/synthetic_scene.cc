#include "tests/surf/synthetic_scene.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace noctua::testing {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Phi(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

uint64_t SplitMix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Uniform in [0, 1) from a hash.
double Unit(uint64_t h) { return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0); }

// One octave of blob noise: each cell of side `cell` holds one Gaussian blob with a random
// centre, sigma in [sigma_min, sigma_max] (3 sigma < cell, so the 3 x 3 neighbouring cells hold
// every blob that matters) and amplitude in [-amp, amp].
double BlobNoise(double a, double b, double cell, double sigma_min, double sigma_max, double amp,
                 uint64_t seed) {
  const int64_t ci = static_cast<int64_t>(std::floor(a / cell));
  const int64_t cj = static_cast<int64_t>(std::floor(b / cell));
  double value = 0;
  for (int64_t j = cj - 1; j <= cj + 1; ++j) {
    for (int64_t i = ci - 1; i <= ci + 1; ++i) {
      uint64_t h = SplitMix(seed ^ SplitMix(static_cast<uint64_t>(i) * 73856093ULL ^
                                            static_cast<uint64_t>(j) * 19349663ULL));
      const double cx = (i + Unit(h)) * cell;
      h = SplitMix(h);
      const double cy = (j + Unit(h)) * cell;
      h = SplitMix(h);
      const double sigma = sigma_min + (sigma_max - sigma_min) * Unit(h);
      h = SplitMix(h);
      const double amplitude = amp * (2 * Unit(h) - 1);
      const double r2 = (a - cx) * (a - cx) + (b - cy) * (b - cy);
      value += amplitude * std::exp(-r2 / (2 * sigma * sigma));
    }
  }
  return value;
}

double Texture(const TexturedRect& rect, double a, double b) {
  double v = rect.base;
  v += BlobNoise(a, b, 0.5, 0.06, 0.16, 0.35, rect.seed * 2 + 1);
  v += BlobNoise(a, b, 0.2, 0.025, 0.06, 0.2, rect.seed * 2 + 2);
  return std::clamp(v, 0.0, 1.0);
}

// Nearest hit of the ray o + t d (t > 0): returns t, fills the brightness.
double Trace(const std::vector<TexturedRect>& scene, const Eigen::Vector3d& o,
             const Eigen::Vector3d& d, double* brightness) {
  double best = std::numeric_limits<double>::infinity();
  for (const TexturedRect& r : scene) {
    const Eigen::Vector3d n = r.u_axis.cross(r.v_axis);
    const double denom = n.dot(d);
    if (std::abs(denom) < 1e-12) continue;
    const double t = n.dot(r.origin - o) / denom;
    if (!(t > 1e-9) || t >= best) continue;
    const Eigen::Vector3d p = o + t * d - r.origin;
    const double a = p.dot(r.u_axis);
    const double b = p.dot(r.v_axis);
    if (r.half_u > 0 && std::abs(a) > r.half_u) continue;
    if (r.half_v > 0 && std::abs(b) > r.half_v) continue;
    best = t;
    *brightness = Texture(r, a, b);
  }
  if (!std::isfinite(best)) *brightness = 0.0;
  return best;
}

}  // namespace

cv::Mat RenderBlobs(int width, int height, double background, const std::vector<Blob>& blobs) {
  cv::Mat image(height, width, CV_32FC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      double v = background;
      for (const Blob& b : blobs) {
        const double px = Phi((x + 0.5 - b.x) / b.sigma) - Phi((x - 0.5 - b.x) / b.sigma);
        const double py = Phi((y + 0.5 - b.y) / b.sigma) - Phi((y - 0.5 - b.y) / b.sigma);
        v += b.amplitude * 2 * kPi * b.sigma * b.sigma * px * py;
      }
      image.at<float>(y, x) = static_cast<float>(v);
    }
  }
  return image;
}

std::vector<TexturedRect> RoomScene() {
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d Y = Eigen::Vector3d::UnitY();
  const Eigen::Vector3d Z = Eigen::Vector3d::UnitZ();
  std::vector<TexturedRect> scene;
  scene.push_back({Eigen::Vector3d(0, 1.2, 0), X, Z, 0, 0, 0.45, 11});          // floor
  scene.push_back({Eigen::Vector3d(0, -1.8, 0), X, Z, 0, 0, 0.55, 12});         // ceiling
  scene.push_back({Eigen::Vector3d(-2.5, 0, 0), Z, Y, 0, 0, 0.5, 13});          // left wall
  scene.push_back({Eigen::Vector3d(2.5, 0, 0), Z, Y, 0, 0, 0.5, 14});           // right wall
  scene.push_back({Eigen::Vector3d(0, 0, 8.0), X, Y, 0, 0, 0.5, 15});           // back wall
  scene.push_back({Eigen::Vector3d(-0.3, 0.4, 4.0), X, Y, 0.8, 0.8, 0.6, 16});  // box face
  return scene;
}

StereoCalibration TestCalibration() {
  StereoCalibration c;
  c.fu = c.fv = 100.0;
  c.cu = 63.5;
  c.cv = 47.5;
  c.baseline = 0.4;
  return c;
}

RenderedStereo RenderStereo(const std::vector<TexturedRect>& scene, const StereoCamera& camera,
                            int width, int height, const SE3& T_camera_scene) {
  const StereoCalibration& k = camera.calibration();
  const SE3 T_scene_camera = T_camera_scene.Inverse();
  const Eigen::Matrix3d& R = T_scene_camera.rotation();
  const Eigen::Vector3d o_left = T_scene_camera.translation();
  const Eigen::Vector3d o_right = T_scene_camera * Eigen::Vector3d(k.baseline, 0, 0);
  RenderedStereo out;
  out.left.create(height, width, CV_8UC1);
  out.right.create(height, width, CV_8UC1);
  out.disparity.create(height, width, CV_32FC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      double sum_l = 0, sum_r = 0, brightness = 0;
      for (int sy = -1; sy <= 1; ++sy) {
        for (int sx = -1; sx <= 1; ++sx) {
          const double u = x + sx / 3.0;
          const double v = y + sy / 3.0;
          const Eigen::Vector3d d = R * Eigen::Vector3d((u - k.cu) / k.fu, (v - k.cv) / k.fv, 1);
          Trace(scene, o_left, d, &brightness);
          sum_l += brightness;
          Trace(scene, o_right, d, &brightness);
          sum_r += brightness;
        }
      }
      out.left.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(sum_l / 9 * 255);
      out.right.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(sum_r / 9 * 255);
      const Eigen::Vector3d d = R * Eigen::Vector3d((x - k.cu) / k.fu, (y - k.cv) / k.fv, 1);
      const double t = Trace(scene, o_left, d, &brightness);  // depth z = t (d has z = 1)
      out.disparity.at<float>(y, x) = static_cast<float>(k.fu * k.baseline / t);
    }
  }
  return out;
}

}  // namespace noctua::testing
