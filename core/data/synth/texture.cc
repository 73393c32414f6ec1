#include "core/data/synth/texture.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace noctua::synth {

float SrgbToLinear(float v) {
  return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}

float LinearToSrgb(float v) {
  v = std::clamp(v, 0.0f, 1.0f);
  return v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

const float* SrgbDecodeTable() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[i] = SrgbToLinear(static_cast<float>(i) / 255.0f);
    return t;
  }();
  return table.data();
}

namespace {

uint8_t EncodeSrgb(float linear) {
  return static_cast<uint8_t>(std::lround(255.0f * LinearToSrgb(linear)));
}

// Index of texel i (any integer) in [0, n) under the wrap mode.
inline int WrapIndex(int i, int n, WrapMode mode) {
  if (mode == WrapMode::kRepeat) {
    i %= n;
    return i < 0 ? i + n : i;
  }
  const int period = 2 * n;
  i %= period;
  if (i < 0) i += period;
  return i < n ? i : period - 1 - i;
}

}  // namespace

Texture::Texture(const Image& srgb, WrapMode wrap, std::string name)
    : wrap_(wrap), name_(std::move(name)) {
  const Image rgb = ToRgb(srgb);
  const float* lut = SrgbDecodeTable();
  Level base;
  base.width = rgb.width();
  base.height = rgb.height();
  base.rgb = rgb.pixels();
  double sum[3] = {0, 0, 0};
  for (size_t i = 0; i < base.rgb.size(); ++i) sum[i % 3] += lut[base.rgb[i]];
  const double n = static_cast<double>(base.width) * base.height;
  mean_ = Rgb(static_cast<float>(sum[0] / n), static_cast<float>(sum[1] / n),
              static_cast<float>(sum[2] / n));
  levels_.push_back(std::move(base));
  while (levels_.back().width > 1 || levels_.back().height > 1) {
    const Level& prev = levels_.back();
    Level next;
    next.width = std::max(1, prev.width / 2);
    next.height = std::max(1, prev.height / 2);
    next.rgb.resize(static_cast<size_t>(next.width) * next.height * 3);
    for (int y = 0; y < next.height; ++y) {
      for (int x = 0; x < next.width; ++x) {
        for (int c = 0; c < 3; ++c) {
          float acc = 0;
          int count = 0;
          for (int dy = 0; dy < 2; ++dy) {
            for (int dx = 0; dx < 2; ++dx) {
              const int sx = std::min(prev.width - 1, 2 * x + dx);
              const int sy = std::min(prev.height - 1, 2 * y + dy);
              acc += lut[prev.rgb[(static_cast<size_t>(sy) * prev.width + sx) * 3 + c]];
              ++count;
            }
          }
          next.rgb[(static_cast<size_t>(y) * next.width + x) * 3 + c] = EncodeSrgb(acc / count);
        }
      }
    }
    levels_.push_back(std::move(next));
  }
}

Rgb Texture::Bilinear(const Level& level, double u, double v) const {
  const double x = u * level.width - 0.5;
  const double y = v * level.height - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const float tx = static_cast<float>(x - fx), ty = static_cast<float>(y - fy);
  // Keep the integer part bounded before converting (coordinates can be large).
  const int ix = static_cast<int>(std::fmod(fx, 1 << 20));
  const int iy = static_cast<int>(std::fmod(fy, 1 << 20));
  const int x0 = WrapIndex(ix, level.width, wrap_), x1 = WrapIndex(ix + 1, level.width, wrap_);
  const int y0 = WrapIndex(iy, level.height, wrap_), y1 = WrapIndex(iy + 1, level.height, wrap_);
  const float* lut = SrgbDecodeTable();
  const uint8_t* p00 = &level.rgb[(static_cast<size_t>(y0) * level.width + x0) * 3];
  const uint8_t* p10 = &level.rgb[(static_cast<size_t>(y0) * level.width + x1) * 3];
  const uint8_t* p01 = &level.rgb[(static_cast<size_t>(y1) * level.width + x0) * 3];
  const uint8_t* p11 = &level.rgb[(static_cast<size_t>(y1) * level.width + x1) * 3];
  const float w00 = (1 - tx) * (1 - ty), w10 = tx * (1 - ty), w01 = (1 - tx) * ty, w11 = tx * ty;
  Rgb out;
  out.r = w00 * lut[p00[0]] + w10 * lut[p10[0]] + w01 * lut[p01[0]] + w11 * lut[p11[0]];
  out.g = w00 * lut[p00[1]] + w10 * lut[p10[1]] + w01 * lut[p01[1]] + w11 * lut[p11[1]];
  out.b = w00 * lut[p00[2]] + w10 * lut[p10[2]] + w01 * lut[p01[2]] + w11 * lut[p11[2]];
  return out;
}

Rgb Texture::Sample(double u, double v, double lod) const {
  if (levels_.empty()) return Rgb(0.5f, 0.5f, 0.5f);
  const int last = static_cast<int>(levels_.size()) - 1;
  if (!(lod > 0)) return Bilinear(levels_[0], u, v);
  if (lod >= last) return Bilinear(levels_[last], u, v);
  const int l0 = static_cast<int>(lod);
  const float t = static_cast<float>(lod - l0);
  const Rgb a = Bilinear(levels_[l0], u, v);
  if (t < 0.02f) return a;
  const Rgb b = Bilinear(levels_[l0 + 1], u, v);
  return a * (1 - t) + b * t;
}

Image DownsampleToFit(const Image& srgb, int max_size) {
  const Image rgb = ToRgb(srgb);
  int factor = 1;
  while (rgb.width() / factor > max_size || rgb.height() / factor > max_size) ++factor;
  if (factor == 1) return rgb;
  const int w = std::max(1, rgb.width() / factor), h = std::max(1, rgb.height() / factor);
  Image out(w, h, 3);
  const float* lut = SrgbDecodeTable();
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        float acc = 0;
        for (int dy = 0; dy < factor; ++dy) {
          for (int dx = 0; dx < factor; ++dx)
            acc += lut[rgb.at(x * factor + dx, y * factor + dy, c)];
        }
        out.at(x, y, c) = EncodeSrgb(acc / static_cast<float>(factor * factor));
      }
    }
  }
  return out;
}

Image Crop(const Image& image, double x0, double y0, double x1, double y1) {
  const int ax = std::clamp(static_cast<int>(x0 * image.width()), 0, image.width() - 1);
  const int ay = std::clamp(static_cast<int>(y0 * image.height()), 0, image.height() - 1);
  const int bx = std::clamp(static_cast<int>(x1 * image.width()), ax + 1, image.width());
  const int by = std::clamp(static_cast<int>(y1 * image.height()), ay + 1, image.height());
  Image out(bx - ax, by - ay, image.channels());
  for (int y = ay; y < by; ++y) {
    std::copy(image.row(y) + static_cast<size_t>(ax) * image.channels(),
              image.row(y) + static_cast<size_t>(bx) * image.channels(), out.row(y - ay));
  }
  return out;
}

}  // namespace noctua::synth
