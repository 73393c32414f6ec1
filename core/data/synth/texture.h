// Textures of the rendered world: 8-bit sRGB texels with a mip pyramid, sampled trilinearly
// in linear light (each texel goes through a 256-entry sRGB-to-linear table before it is
// blended, so filtering is exact in linear RGB).
// Thread-safety: a built Texture is immutable; Sample may be called from any thread.
#ifndef NOCTUA_CORE_DATA_SYNTH_TEXTURE_H_
#define NOCTUA_CORE_DATA_SYNTH_TEXTURE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "core/data/image.h"

namespace noctua::synth {

// A linear RGB colour (or radiance).
struct Rgb {
  float r = 0, g = 0, b = 0;
  Rgb() = default;
  constexpr Rgb(float r_, float g_, float b_) : r(r_), g(g_), b(b_) {}
  Rgb operator+(const Rgb& o) const { return {r + o.r, g + o.g, b + o.b}; }
  Rgb operator*(const Rgb& o) const { return {r * o.r, g * o.g, b * o.b}; }
  Rgb operator*(float s) const { return {r * s, g * s, b * s}; }
  Rgb& operator+=(const Rgb& o) {
    r += o.r;
    g += o.g;
    b += o.b;
    return *this;
  }
  float Luminance() const { return 0.2126f * r + 0.7152f * g + 0.0722f * b; }
};

// sRGB transfer functions (IEC 61966-2-1).
float SrgbToLinear(float v);  // v in [0, 1]
float LinearToSrgb(float v);  // v in [0, 1]
// The 256-entry decoding table.
const float* SrgbDecodeTable();

enum class WrapMode {
  kRepeat,  // tileable textures
  kMirror,  // photographs: mirrored repetition hides the seams
};

class Texture {
 public:
  Texture() = default;
  // From an 8-bit sRGB image (grey or RGB); builds the mip pyramid.
  Texture(const Image& srgb, WrapMode wrap, std::string name);

  const std::string& name() const { return name_; }
  int width() const { return levels_.empty() ? 0 : levels_[0].width; }
  int height() const { return levels_.empty() ? 0 : levels_[0].height; }
  int num_levels() const { return static_cast<int>(levels_.size()); }
  bool empty() const { return levels_.empty(); }
  // Mean linear colour of the whole texture.
  const Rgb& mean() const { return mean_; }

  // Linear RGB at texture coordinates (u, v), in texture widths and heights (1 = once
  // across), wrapped by the texture's mode. `lod` is the mip level (log2 of texels per
  // pixel footprint; 0 = full resolution), blended between the two nearest levels.
  Rgb Sample(double u, double v, double lod) const;

 private:
  struct Level {
    int width = 0, height = 0;
    std::vector<uint8_t> rgb;  // sRGB, 3 bytes per texel
  };
  Rgb Bilinear(const Level& level, double u, double v) const;

  std::vector<Level> levels_;
  WrapMode wrap_ = WrapMode::kRepeat;
  Rgb mean_;
  std::string name_;
};

// Box-filter downsampling in linear light until both sides are <= max_size (aspect kept).
Image DownsampleToFit(const Image& srgb, int max_size);
// The sub-image of fractions [x0, x1) x [y0, y1) of the width and height.
Image Crop(const Image& image, double x0, double y0, double x1, double y1);

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_TEXTURE_H_
