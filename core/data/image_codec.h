// Image decoding and encoding for the whole system (loader, renderer, localization service):
// PNG through libpng, JPEG through libjpeg, float images as PFM. No OpenCV imgcodecs (the GPU
// build cannot bring it along).
//
// Errors are Status values, never exceptions or longjmps out of this module:
//   DATA_LOSS         corrupt or truncated data (bad signature, CRC, inflate or Huffman errors,
//                     data ending early); the message says what the library reported;
//   UNIMPLEMENTED     a valid file this module does not handle (an unknown format, CMYK JPEG,
//                     a PFM with three channels);
//   INVALID_ARGUMENT  sizes out of range (see ValidateImageSize), bad encoder arguments;
//   NOT_FOUND         (file functions) the file does not exist.
// File functions prefix every message with the path.
//
// Float images use PFM (the portable float map): the text header "Pf\n<width> <height>\n<scale>\n"
// followed by width * height IEEE-754 float32 values, rows from the BOTTOM row up (as the
// format defines it), little-endian when scale < 0 (what WriteFloatImageFile writes: -1).
// Lossless for every float, +inf and NaN included, and read by numpy, OpenCV and most tools.
//
// Thread-safety: every function is reentrant (no global state; libpng/libjpeg contexts are
// per call).
#ifndef NOCTUA_CORE_DATA_IMAGE_CODEC_H_
#define NOCTUA_CORE_DATA_IMAGE_CODEC_H_

#include <string>
#include <string_view>

#include "core/data/image.h"
#include "core/util/status.h"

namespace noctua {

enum class ImageFormat { kPng, kJpeg, kPfm };

// The format from the first bytes (PNG signature, JPEG SOI marker, "Pf"); UNIMPLEMENTED when
// none matches, DATA_LOSS when the data is empty.
StatusOr<ImageFormat> DetectImageFormat(std::string_view bytes);

// The format from a file name's extension: .png, .jpg/.jpeg (any case), .pfm.
// INVALID_ARGUMENT otherwise.
StatusOr<ImageFormat> ImageFormatFromPath(std::string_view path);

// Decodes PNG or JPEG bytes. `channels`: 0 keeps the stored layout (grey stays 1 channel,
// everything else becomes 3: palettes are expanded, alpha is dropped, 16-bit samples are
// reduced to 8 bits); 1 or 3 converts (grey from RGB with ToGrey's weights).
StatusOr<Image> DecodeImage(std::string_view bytes, int channels = 0);
StatusOr<Image> DecodePng(std::string_view bytes, int channels = 0);
StatusOr<Image> DecodeJpeg(std::string_view bytes, int channels = 0);

// PNG bytes of an 8-bit grey or RGB image. compression_level 0 (none, fastest) to 9 (zlib);
// the default 3 writes about 10% larger files than 6 in about half the time.
StatusOr<std::string> EncodePng(const Image& image, int compression_level = 3);
// Baseline JPEG, quality 1 to 100, 4:2:0 chroma subsampling for RGB.
StatusOr<std::string> EncodeJpeg(const Image& image, int quality = 95);

struct ImageWriteOptions {
  int png_compression_level = 3;
  int jpeg_quality = 95;
};

// Reads and decodes a PNG or JPEG file (format from the bytes, not the name).
StatusOr<Image> ReadImageFile(const std::string& path, int channels = 0);
// Encodes by the path's extension (.png, .jpg, .jpeg) and writes it through a temporary file
// and a rename, so readers never see a partial image (no fsync: datasets are rewritten, not
// repaired, after a crash). The parent directory must exist.
Status WriteImageFile(const std::string& path, const Image& image,
                      const ImageWriteOptions& options = {});

// PFM bytes (little-endian, scale -1) and back. DecodePfm accepts both byte orders, rejects
// "PF" (three channels) as UNIMPLEMENTED and short data as DATA_LOSS.
std::string EncodePfm(const FloatImage& image);
StatusOr<FloatImage> DecodePfm(std::string_view bytes);
StatusOr<FloatImage> ReadFloatImageFile(const std::string& path);
// Writes through a temporary file and a rename, like WriteImageFile.
Status WriteFloatImageFile(const std::string& path, const FloatImage& image);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_IMAGE_CODEC_H_
