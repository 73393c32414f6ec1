#include "core/data/image.h"

#include <fmt/format.h>

#include <cstring>

namespace noctua {

Status ValidateImageSize(int width, int height, int channels) {
  if (width < 1 || height < 1 || width > kMaxImageDimension || height > kMaxImageDimension) {
    return InvalidArgumentError(
        fmt::format("image size {} x {} out of range [1, {}]", width, height, kMaxImageDimension));
  }
  if (static_cast<int64_t>(width) * height > kMaxImagePixels) {
    return InvalidArgumentError(
        fmt::format("image size {} x {} exceeds {} pixels", width, height, kMaxImagePixels));
  }
  if (channels != 1 && channels != 3) {
    return InvalidArgumentError(fmt::format("image channels must be 1 or 3 (got {})", channels));
  }
  return Status::Ok();
}

StatusOr<Image> Image::Create(int width, int height, int channels) {
  NOCTUA_RETURN_IF_ERROR(ValidateImageSize(width, height, channels));
  return Image(width, height, channels);
}

Image ToGrey(const Image& image) {
  if (image.channels() != 3) return image;
  Image out(image.width(), image.height(), 1);
  const uint8_t* src = image.data();
  uint8_t* dst = out.data();
  const size_t n = static_cast<size_t>(image.width()) * image.height();
  // Fixed point with 15 fractional bits, rounded: the weights 0.299, 0.587, 0.114.
  constexpr int kR = 9798, kG = 19235, kB = 3735;  // sum 32768
  for (size_t i = 0; i < n; ++i, src += 3) {
    dst[i] = static_cast<uint8_t>((kR * src[0] + kG * src[1] + kB * src[2] + (1 << 14)) >> 15);
  }
  return out;
}

Image ToRgb(const Image& image) {
  if (image.channels() != 1) return image;
  Image out(image.width(), image.height(), 3);
  const uint8_t* src = image.data();
  uint8_t* dst = out.data();
  const size_t n = static_cast<size_t>(image.width()) * image.height();
  for (size_t i = 0; i < n; ++i, dst += 3) dst[0] = dst[1] = dst[2] = src[i];
  return out;
}

StatusOr<FloatImage> FloatImage::Create(int width, int height, float fill) {
  NOCTUA_RETURN_IF_ERROR(ValidateImageSize(width, height, 1));
  return FloatImage(width, height, fill);
}

bool operator==(const FloatImage& a, const FloatImage& b) {
  return a.width_ == b.width_ && a.height_ == b.height_ && a.values_.size() == b.values_.size() &&
         (a.values_.empty() ||
          std::memcmp(a.values_.data(), b.values_.data(), a.values_.size() * sizeof(float)) == 0);
}

}  // namespace noctua
