#include "core/data/image_header.h"

#include <cstdint>
#include <cstring>

#include <fmt/format.h>

#include "core/data/image_codec.h"

namespace noctua {
namespace {

uint32_t BigEndian32(const unsigned char* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}
int BigEndian16(const unsigned char* p) { return (p[0] << 8) | p[1]; }

StatusOr<ImageHeaderSize> PeekPngSize(std::string_view bytes) {
  // Signature (8), IHDR length (4), "IHDR" (4), width (4), height (4).
  if (bytes.size() < 24) {
    return InvalidArgumentError(
        fmt::format("corrupt PNG: truncated header ({} bytes)", bytes.size()));
  }
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  if (std::memcmp(p + 12, "IHDR", 4) != 0) {
    return InvalidArgumentError("corrupt PNG: first chunk is not IHDR");
  }
  const uint32_t w = BigEndian32(p + 16), h = BigEndian32(p + 20);
  // PNG limits both to 2^31 - 1; anything above our int range is refused as too large later.
  ImageHeaderSize size;
  size.width = w > 0x7fffffffu ? 0x7fffffff : static_cast<int>(w);
  size.height = h > 0x7fffffffu ? 0x7fffffff : static_cast<int>(h);
  return size;
}

StatusOr<ImageHeaderSize> PeekJpegSize(std::string_view bytes) {
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  const size_t n = bytes.size();
  size_t i = 2;  // after SOI
  while (i < n) {
    if (p[i] != 0xFF) {
      return InvalidArgumentError(fmt::format("corrupt JPEG: expected a marker at offset {}", i));
    }
    while (i < n && p[i] == 0xFF) ++i;  // fill bytes
    if (i >= n) break;
    const unsigned char marker = p[i++];
    // Markers without a length: TEM, RSTn, SOI. EOI before a frame header: no image.
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD8)) continue;
    if (marker == 0xD9) break;
    if (i + 2 > n) break;
    const int length = BigEndian16(p + i);
    if (length < 2) {
      return InvalidArgumentError(
          fmt::format("corrupt JPEG: segment length {} at offset {}", length, i));
    }
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 &&
                     marker != 0xCC;
    if (sof) {
      // length (2), precision (1), height (2), width (2).
      if (length < 7 || i + 7 > n) break;
      ImageHeaderSize size;
      size.height = BigEndian16(p + i + 3);
      size.width = BigEndian16(p + i + 5);
      if (size.height == 0) {
        // The height would come later in a DNL segment, which libjpeg does not support.
        return InvalidArgumentError("unsupported JPEG: frame header without a height (DNL)");
      }
      return size;
    }
    i += static_cast<size_t>(length);
  }
  return InvalidArgumentError("corrupt JPEG: no frame header (truncated or not an image)");
}

}  // namespace

StatusOr<ImageHeaderSize> PeekImageSize(std::string_view bytes) {
  StatusOr<ImageFormat> format = DetectImageFormat(bytes);
  if (!format.ok() || *format == ImageFormat::kPfm) {
    return InvalidArgumentError("not a PNG or JPEG image");
  }
  return *format == ImageFormat::kPng ? PeekPngSize(bytes) : PeekJpegSize(bytes);
}

}  // namespace noctua
