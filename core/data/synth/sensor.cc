#include "core/data/synth/sensor.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/data/synth/random.h"
#include "core/data/synth/texture.h"

namespace noctua::synth {
namespace {

Rgb BilinearAt(const RadianceImage& img, double x, double y) {
  x = std::clamp(x, 0.0, img.width - 1.0);
  y = std::clamp(y, 0.0, img.height - 1.0);
  const int x0 = std::min(static_cast<int>(x), img.width - 2 < 0 ? 0 : img.width - 2);
  const int y0 = std::min(static_cast<int>(y), img.height - 2 < 0 ? 0 : img.height - 2);
  const int x1 = std::min(x0 + 1, img.width - 1), y1 = std::min(y0 + 1, img.height - 1);
  const float fx = static_cast<float>(x - x0), fy = static_cast<float>(y - y0);
  return (img.at(x0, y0) * (1 - fx) + img.at(x1, y0) * fx) * (1 - fy) +
         (img.at(x0, y1) * (1 - fx) + img.at(x1, y1) * fx) * fy;
}

// Motion blur by gathering along each pixel's image motion over the exposure.
RadianceImage Blur(const RadianceImage& in, const FloatImage& depth, const CameraMotion& m,
                   double exposure_s) {
  RadianceImage out = in;
  const Eigen::Vector3d half_step = 0.5 * exposure_s * m.velocity_camera;
  if (half_step.norm() < 1e-6) return out;
  for (int y = 0; y < in.height; ++y) {
    for (int x = 0; x < in.width; ++x) {
      const float z = depth.at(x, y);
      if (!std::isfinite(z) || z <= 0) continue;
      const Eigen::Vector3d p((x - m.cu) * z / m.fu, (y - m.cv) * z / m.fv, z);
      const Eigen::Vector3d q = p - half_step;  // where the point is at the exposure's end
      if (q.z() <= 0.05) continue;
      const double du = m.fu * q.x() / q.z() + m.cu - x, dv = m.fv * q.y() / q.z() + m.cv - y;
      const double len = std::hypot(du, dv);
      if (len < 0.35) continue;
      const int steps = std::min(8, static_cast<int>(std::ceil(len)));
      Rgb sum;
      for (int k = -steps; k <= steps; ++k) {
        const double f = static_cast<double>(k) / steps;
        sum += BilinearAt(in, x + f * du, y + f * dv);
      }
      out.at(x, y) = sum * (1.0f / static_cast<float>(2 * steps + 1));
    }
  }
  return out;
}

// A Gaussian blur of a small image (separable, clamped edges).
void GaussianBlur(std::vector<Rgb>* img, int w, int h, double sigma) {
  const int r = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
  std::vector<float> k(static_cast<size_t>(2 * r + 1));
  float sum = 0;
  for (int i = -r; i <= r; ++i) {
    k[static_cast<size_t>(i + r)] = static_cast<float>(std::exp(-0.5 * i * i / (sigma * sigma)));
    sum += k[static_cast<size_t>(i + r)];
  }
  for (float& v : k) v /= sum;
  std::vector<Rgb> tmp(img->size());
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      Rgb acc;
      for (int i = -r; i <= r; ++i) {
        const int xx = std::clamp(x + i, 0, w - 1);
        acc += (*img)[static_cast<size_t>(y) * w + xx] * k[static_cast<size_t>(i + r)];
      }
      tmp[static_cast<size_t>(y) * w + x] = acc;
    }
  }
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      Rgb acc;
      for (int i = -r; i <= r; ++i) {
        const int yy = std::clamp(y + i, 0, h - 1);
        acc += tmp[static_cast<size_t>(yy) * w + x] * k[static_cast<size_t>(i + r)];
      }
      (*img)[static_cast<size_t>(y) * w + x] = acc;
    }
  }
}

// A Poisson draw by inversion of the CDF (for few photons), from a uniform u in [0, 1).
double Poisson(double mean, double u) {
  double p = std::exp(-mean), cdf = p;
  int k = 0;
  while (u > cdf && k < 200) {
    ++k;
    p *= mean / k;
    cdf += p;
  }
  return k;
}

}  // namespace

Exposure AutoExposure(const RadianceImage& radiance, const SynthSensorOptions& o) {
  double sum = 0, weight = 0;
  const double cx = 0.5 * radiance.width, cy = 0.5 * radiance.height;
  for (int y = 0; y < radiance.height; y += 2) {
    for (int x = 0; x < radiance.width; x += 2) {
      const double dx = (x - cx) / cx, dy = (y - cy) / cy;
      const double w = 1.0 / (1.0 + dx * dx + dy * dy);  // centre-weighted
      sum += w * radiance.at(x, y).Luminance();
      weight += w;
    }
  }
  const double mean = std::max(sum / std::max(weight, 1e-12), 1e-12);
  // Wanted normalised-signal scale, then time first, gain when time runs out.
  const double wanted = o.ae_target / mean;
  const double per_second = o.electrons_per_radiance_second / o.full_well;
  Exposure e;
  e.time_s = std::clamp(wanted / per_second, o.min_exposure_s, o.max_exposure_s);
  e.gain = std::clamp(wanted / (per_second * e.time_s), 1.0, o.max_gain);
  return e;
}

Image Develop(const RadianceImage& radiance, const FloatImage& depth, const Exposure& exposure,
              const CameraMotion* motion, const SynthSensorOptions& o, uint64_t noise_key) {
  const int w = radiance.width, h = radiance.height;
  const RadianceImage blurred =
      (motion && o.motion_blur) ? Blur(radiance, depth, *motion, exposure.time_s) : radiance;
  const double scale = exposure.Scale(o);
  const double electrons_per_unit = exposure.time_s * o.electrons_per_radiance_second;
  const double gain_to_signal = exposure.gain / o.full_well;
  const double gain_fraction = (exposure.gain - 1.0) / std::max(1e-9, o.max_gain - 1.0);

  // Bloom from whatever exceeds saturation, at a quarter of the resolution.
  std::vector<Rgb> bloom;
  const int bw = std::max(1, w / 4), bh = std::max(1, h / 4);
  if (o.glare && o.glare_strength > 0) {
    bloom.assign(static_cast<size_t>(bw) * bh, Rgb());
    bool any = false;
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const Rgb s = blurred.at(x, y) * static_cast<float>(scale);
        const Rgb excess(std::max(0.0f, s.r - 1), std::max(0.0f, s.g - 1), std::max(0.0f, s.b - 1));
        if (excess.r + excess.g + excess.b <= 0) continue;
        any = true;
        bloom[static_cast<size_t>(std::min(y / 4, bh - 1)) * bw + std::min(x / 4, bw - 1)] +=
            excess * (1.0f / 16.0f);
      }
    }
    if (any) {
      GaussianBlur(&bloom, bw, bh, std::max(1.0, 0.012 * w));
    } else {
      bloom.clear();
    }
  }

  Image out(w, h, 3);
  const double rmax2 = 0.25 * (static_cast<double>(w) * w + static_cast<double>(h) * h);
  for (int y = 0; y < h; ++y) {
    const double row_offset = o.row_noise / 255.0 * gain_fraction *
                              HashNormal(noise_key, 0x726f77, static_cast<uint64_t>(y));
    uint8_t* dst = out.row(y);
    for (int x = 0; x < w; ++x) {
      const double dx = x - 0.5 * w, dy = y - 0.5 * h;
      const double vignette = 1.0 - o.vignetting * (dx * dx + dy * dy) / rmax2;
      const Rgb& L = blurred.at(x, y);
      Rgb glow;
      if (!bloom.empty()) {
        const double bx = std::clamp((x + 0.5) / 4.0 - 0.5, 0.0, bw - 1.0);
        const double by = std::clamp((y + 0.5) / 4.0 - 0.5, 0.0, bh - 1.0);
        const int x0 = static_cast<int>(bx), y0 = static_cast<int>(by);
        const int x1 = std::min(x0 + 1, bw - 1), y1 = std::min(y0 + 1, bh - 1);
        const float fx = static_cast<float>(bx - x0), fy = static_cast<float>(by - y0);
        auto at = [&](int xx, int yy) { return bloom[static_cast<size_t>(yy) * bw + xx]; };
        glow = (at(x0, y0) * (1 - fx) + at(x1, y0) * fx) * (1 - fy) +
               (at(x0, y1) * (1 - fx) + at(x1, y1) * fx) * fy;
        glow = glow * static_cast<float>(o.glare_strength * 16.0);
      }
      const float channels[3] = {L.r, L.g, L.b};
      const float glows[3] = {glow.r, glow.g, glow.b};
      const uint64_t pixel_hash =
          HashU64(noise_key, static_cast<uint64_t>(y) * 65536u + static_cast<uint64_t>(x));
      for (int c = 0; c < 3; ++c) {
        // Two independent normals (Box-Muller) per channel: shot and read noise in electrons,
        // quantiser noise after the gain.
        const uint64_t k =
            SplitMix64(pixel_hash + 0x9e3779b97f4a7c15ULL * static_cast<uint64_t>(c + 1));
        const double u1 = (static_cast<double>(k >> 40) + 0.5) * 0x1.0p-24;
        const double u2 = static_cast<double>(k & 0xffffff) * 0x1.0p-24;
        const double radius = std::sqrt(-2.0 * std::log(u1));
        const double z1 = radius * std::cos(6.283185307179586 * u2);
        const double z2 = radius * std::sin(6.283185307179586 * u2);
        const double electrons =
            std::min(4.0 * o.full_well, std::max(0.0, channels[c] * vignette * electrons_per_unit));
        double e;
        if (electrons >= 30) {
          e = electrons + std::sqrt(electrons + o.read_noise * o.read_noise) * z1;
        } else {
          e = Poisson(electrons, BitsToUnit(SplitMix64(k))) + o.read_noise * z1;
        }
        double s = e * gain_to_signal + o.adc_noise / 255.0 * z2 + row_offset + glows[c];
        const float v = LinearToSrgb(static_cast<float>(std::clamp(s, 0.0, 1.0)));
        dst[x * 3 + c] = static_cast<uint8_t>(std::lround(v * 255.0f));
      }
    }
  }
  return out;
}

}  // namespace noctua::synth
