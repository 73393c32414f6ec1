// Plain image types of the data pipeline: 8-bit images (grey or RGB) and float32 single-channel
// images (depth, disparity). Pixels are row-major, channels interleaved, rows without padding:
// the byte of channel c at column x, row y is data()[(y * width + x) * channels + c].
// Thread-safety: value types; const methods may be called concurrently.
#ifndef NOCTUA_CORE_DATA_IMAGE_H_
#define NOCTUA_CORE_DATA_IMAGE_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/util/status.h"

namespace noctua {

// Largest width or height any image may have, and the largest pixel count: the decoders
// reject headers beyond these before allocating (a corrupt header cannot ask for gigabytes).
inline constexpr int kMaxImageDimension = 1 << 15;
inline constexpr int64_t kMaxImagePixels = int64_t{1} << 28;

// INVALID_ARGUMENT unless 1 <= width, height <= kMaxImageDimension, width * height <=
// kMaxImagePixels and channels is 1 or 3 (pass channels = 1 for float images).
Status ValidateImageSize(int width, int height, int channels);

// An 8-bit image with 1 (grey) or 3 (RGB, in that order) channels.
class Image {
 public:
  Image() = default;  // empty: 0 x 0
  // Zero-filled. The size must pass ValidateImageSize (checked with Create, else undefined).
  Image(int width, int height, int channels)
      : width_(width),
        height_(height),
        channels_(channels),
        pixels_(static_cast<size_t>(width) * height * channels, 0) {}
  // Zero-filled, after ValidateImageSize.
  static StatusOr<Image> Create(int width, int height, int channels);

  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return channels_; }
  bool empty() const { return pixels_.empty(); }
  size_t row_bytes() const { return static_cast<size_t>(width_) * channels_; }
  size_t size_bytes() const { return pixels_.size(); }

  uint8_t* data() { return pixels_.data(); }
  const uint8_t* data() const { return pixels_.data(); }
  uint8_t* row(int y) { return pixels_.data() + y * row_bytes(); }
  const uint8_t* row(int y) const { return pixels_.data() + y * row_bytes(); }
  uint8_t& at(int x, int y, int c = 0) { return pixels_[(y * row_bytes()) + x * channels_ + c]; }
  uint8_t at(int x, int y, int c = 0) const {
    return pixels_[(y * row_bytes()) + x * channels_ + c];
  }
  const std::vector<uint8_t>& pixels() const { return pixels_; }

  // Same size, channels and bytes.
  friend bool operator==(const Image& a, const Image& b) {
    return a.width_ == b.width_ && a.height_ == b.height_ && a.channels_ == b.channels_ &&
           a.pixels_ == b.pixels_;
  }
  friend bool operator!=(const Image& a, const Image& b) { return !(a == b); }

 private:
  int width_ = 0;
  int height_ = 0;
  int channels_ = 0;
  std::vector<uint8_t> pixels_;
};

// Grey from RGB with the ITU-R BT.601 weights (0.299 R + 0.587 G + 0.114 B, rounded), the
// weights OpenCV's RGB2GRAY uses; a grey image is returned as is. RGB from grey repeats it.
Image ToGrey(const Image& image);
Image ToRgb(const Image& image);

// A float32 image with one channel: depth in metres, disparity in pixels.
class FloatImage {
 public:
  FloatImage() = default;
  // Filled with `fill`. The size must pass ValidateImageSize(width, height, 1).
  FloatImage(int width, int height, float fill = 0.0f)
      : width_(width), height_(height), values_(static_cast<size_t>(width) * height, fill) {}
  static StatusOr<FloatImage> Create(int width, int height, float fill = 0.0f);

  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return values_.empty(); }
  size_t size() const { return values_.size(); }

  float* data() { return values_.data(); }
  const float* data() const { return values_.data(); }
  float* row(int y) { return values_.data() + static_cast<size_t>(y) * width_; }
  const float* row(int y) const { return values_.data() + static_cast<size_t>(y) * width_; }
  float& at(int x, int y) { return values_[static_cast<size_t>(y) * width_ + x]; }
  float at(int x, int y) const { return values_[static_cast<size_t>(y) * width_ + x]; }
  const std::vector<float>& values() const { return values_; }

  // Same size and bit-identical values (so NaN == NaN and 0.0 != -0.0).
  friend bool operator==(const FloatImage& a, const FloatImage& b);
  friend bool operator!=(const FloatImage& a, const FloatImage& b) { return !(a == b); }

 private:
  int width_ = 0;
  int height_ = 0;
  std::vector<float> values_;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_IMAGE_H_
