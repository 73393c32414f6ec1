#include "core/features/surf_descriptor.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace noctua {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct OrientationSample {
  int i, j;
  double weight;
};

// The sample offsets inside radius 6 (in units of s) with their Gaussian weights, sigma 2.5.
const std::vector<OrientationSample>& OrientationSamples() {
  static const std::vector<OrientationSample> samples = [] {
    std::vector<OrientationSample> v;
    const double inv_two_sigma_sq = 1.0 / (2.0 * 2.5 * 2.5);
    for (int j = -6; j <= 6; ++j) {
      for (int i = -6; i <= 6; ++i) {
        if (i * i + j * j > 36) continue;
        v.push_back({i, j, std::exp(-(i * i + j * j) * inv_two_sigma_sq)});
      }
    }
    return v;
  }();
  return samples;
}

// exp(-(u^2 + v^2) / (2 (3.3 s)^2)) at the descriptor samples u = (k - 9.5) s, v = (l - 9.5) s:
// independent of s, so one table of 20 x 20.
const std::array<double, 400>& DescriptorWeights() {
  static const std::array<double, 400> table = [] {
    std::array<double, 400> t{};
    const double inv_two_sigma_sq = 1.0 / (2.0 * 3.3 * 3.3);
    for (int l = 0; l < 20; ++l) {
      for (int k = 0; k < 20; ++k) {
        const double u = k - 9.5, v = l - 9.5;
        t[static_cast<size_t>(20 * l + k)] = std::exp(-(u * u + v * v) * inv_two_sigma_sq);
      }
    }
    return t;
  }();
  return table;
}

}  // namespace

HaarResponse ComputeHaarResponse(const IntegralImage& ii, double x, double y, double side) {
  const double h = 0.5 * side;
  const double xs[3] = {x - h, x, x + h};
  const double ys[3] = {y - h, y, y + h};
  double F[3][3];  // F[row][col] = Integral(xs[col], ys[row])
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) F[r][c] = ii.Integral(xs[c], ys[r]);
  }
  const auto box = [&F](int c0, int r0, int c1, int r1) {
    return F[r1][c1] - F[r0][c1] - F[r1][c0] + F[r0][c0];
  };
  const double inv_half_area = 2.0 / (side * side);
  HaarResponse out;
  out.dx = (box(1, 0, 2, 2) - box(0, 0, 1, 2)) * inv_half_area;
  out.dy = (box(0, 1, 2, 2) - box(0, 0, 2, 1)) * inv_half_area;
  return out;
}

double ComputeSurfOrientation(const IntegralImage& ii, double x, double y, double scale) {
  const std::vector<OrientationSample>& samples = OrientationSamples();
  struct Response {
    double phi, rx, ry;
  };
  std::vector<Response> r;
  r.reserve(3 * samples.size());
  const double side = 4.0 * scale;
  for (const OrientationSample& s : samples) {
    const HaarResponse h = ComputeHaarResponse(ii, x + s.i * scale, y + s.j * scale, side);
    const double rx = s.weight * h.dx;
    const double ry = s.weight * h.dy;
    if (rx == 0 && ry == 0) continue;  // adds nothing to any window
    double phi = std::atan2(ry, rx);
    if (phi < 0) phi += 2.0 * kPi;  // [0, 2 pi)
    r.push_back({phi, rx, ry});
  }
  if (r.empty()) return 0.0;
  // Sorted by angle and repeated one turn below and above, a window (c - pi/6, c + pi/6) with
  // c in [0, 2 pi) is a contiguous range; prefix sums give its vector sum.
  const size_t n = r.size();
  for (size_t k = 0; k < n; ++k) r.push_back({r[k].phi - 2.0 * kPi, r[k].rx, r[k].ry});
  for (size_t k = 0; k < n; ++k) r.push_back({r[k].phi + 2.0 * kPi, r[k].rx, r[k].ry});
  std::sort(r.begin(), r.end(), [](const Response& a, const Response& b) { return a.phi < b.phi; });
  std::vector<double> phi(r.size()), cx(r.size() + 1, 0.0), cy(r.size() + 1, 0.0);
  for (size_t k = 0; k < r.size(); ++k) {
    phi[k] = r[k].phi;
    cx[k + 1] = cx[k] + r[k].rx;
    cy[k + 1] = cy[k] + r[k].ry;
  }
  double best_x = 0, best_y = 0, best_norm = 0;
  constexpr int kWindows = 72;  // 5 degree steps
  constexpr double kHalfWindow = kPi / 6.0;
  for (int w = 0; w < kWindows; ++w) {
    const double centre = w * (2.0 * kPi / kWindows);
    // Samples with centre - pi/6 < phi < centre + pi/6.
    const size_t lo = static_cast<size_t>(
        std::upper_bound(phi.begin(), phi.end(), centre - kHalfWindow) - phi.begin());
    const size_t hi = static_cast<size_t>(
        std::lower_bound(phi.begin(), phi.end(), centre + kHalfWindow) - phi.begin());
    if (hi <= lo) continue;
    const double sx = cx[hi] - cx[lo];
    const double sy = cy[hi] - cy[lo];
    const double norm = sx * sx + sy * sy;
    if (norm > best_norm) {
      best_norm = norm;
      best_x = sx;
      best_y = sy;
    }
  }
  return best_norm > 0 ? std::atan2(best_y, best_x) : 0.0;
}

void ComputeSurfDescriptor(const IntegralImage& ii, double x, double y, double scale, double angle,
                           float* out) {
  const double co = std::cos(angle);
  const double si = std::sin(angle);
  const double side = 2.0 * scale;
  const std::array<double, 400>& weights = DescriptorWeights();
  std::array<double, kSurfDescriptorSize> d{};
  for (int l = 0; l < 20; ++l) {  // rows of samples (along the window's v axis)
    const double v = (l - 9.5) * scale;
    for (int k = 0; k < 20; ++k) {  // columns (along u)
      const double u = (k - 9.5) * scale;
      const double px = x + u * co - v * si;
      const double py = y + u * si + v * co;
      const HaarResponse h = ComputeHaarResponse(ii, px, py, side);
      const double g = weights[static_cast<size_t>(20 * l + k)];
      const double du = g * (co * h.dx + si * h.dy);   // response along the window's u axis
      const double dv = g * (-si * h.dx + co * h.dy);  // and along v
      double* sub = d.data() + 4 * (4 * (l / 5) + k / 5);
      sub[0] += du;
      sub[1] += dv;
      sub[2] += std::abs(du);
      sub[3] += std::abs(dv);
    }
  }
  double norm_sq = 0;
  for (double value : d) norm_sq += value * value;
  const double inv = norm_sq > 0 ? 1.0 / std::sqrt(norm_sq) : 0.0;
  for (int i = 0; i < kSurfDescriptorSize; ++i)
    out[i] = static_cast<float>(d[static_cast<size_t>(i)] * inv);
}

void AssignSurfOrientations(const IntegralImage& ii, bool upright,
                            std::vector<SurfKeypoint>* keypoints) {
  for (SurfKeypoint& kp : *keypoints) {
    kp.angle = upright ? 0.0 : ComputeSurfOrientation(ii, kp.x, kp.y, kp.scale);
  }
}

cv::Mat ComputeSurfDescriptors(const IntegralImage& ii,
                               const std::vector<SurfKeypoint>& keypoints) {
  cv::Mat out(static_cast<int>(keypoints.size()), kSurfDescriptorSize, CV_32F);
  for (size_t i = 0; i < keypoints.size(); ++i) {
    const SurfKeypoint& kp = keypoints[i];
    ComputeSurfDescriptor(ii, kp.x, kp.y, kp.scale, kp.angle, out.ptr<float>(static_cast<int>(i)));
  }
  return out;
}

}  // namespace noctua
