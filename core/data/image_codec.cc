#include "core/data/image_codec.h"

#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <thread>

// libjpeg's header needs size_t and FILE declared first.
#include <fmt/format.h>
#include <jpeglib.h>
#include <png.h>

#include "core/util/files.h"

namespace noctua {
namespace {

// libpng and libjpeg report errors by longjmp. The helpers below that call into them hold only
// trivially destructible locals, and every buffer they write into is allocated by their
// caller before the call, so no C++ destructor is ever skipped.

constexpr size_t kMessageSize = 256;

Status ConvertChannels(Image image, int channels, StatusOr<Image>* out) {
  if (channels == 0 || channels == image.channels()) {
    *out = std::move(image);
  } else if (channels == 1) {
    *out = ToGrey(image);
  } else {
    *out = ToRgb(image);
  }
  return Status::Ok();
}

Status CheckRequestedChannels(int channels) {
  if (channels != 0 && channels != 1 && channels != 3) {
    return InvalidArgumentError(
        fmt::format("requested channels must be 0 (as stored), 1 or 3 (got {})", channels));
  }
  return Status::Ok();
}

// ---- PNG ----------------------------------------------------------------------------------

struct PngState {
  png_structp png = nullptr;
  png_infop info = nullptr;
  const unsigned char* data = nullptr;
  size_t size = 0;
  size_t pos = 0;
  std::string* out = nullptr;  // encoder output (allocated by the caller)
  char message[kMessageSize] = {0};
};

void PngError(png_structp png, png_const_charp msg) {
  auto* s = static_cast<PngState*>(png_get_error_ptr(png));
  std::snprintf(s->message, kMessageSize, "%s", msg);
  png_longjmp(png, 1);
}

void PngWarning(png_structp, png_const_charp) {}  // e.g. known-incorrect sRGB profiles

void PngRead(png_structp png, png_bytep dst, png_size_t n) {
  auto* s = static_cast<PngState*>(png_get_io_ptr(png));
  if (s->size - s->pos < n) {
    std::snprintf(s->message, kMessageSize, "truncated: needed %zu more bytes at offset %zu of %zu",
                  n, s->pos, s->size);
    png_longjmp(png, 1);
  }
  std::memcpy(dst, s->data + s->pos, n);
  s->pos += n;
}

struct PngHeader {
  png_uint_32 width = 0;
  png_uint_32 height = 0;
  int channels = 0;
  size_t row_bytes = 0;
  int passes = 1;
};

// Reads up to the first row and sets the transforms to 8-bit grey or RGB.
bool PngReadHeader(PngState* s, PngHeader* h) {
  if (setjmp(png_jmpbuf(s->png))) return false;
  png_set_read_fn(s->png, s, PngRead);
  png_read_info(s->png, s->info);
  int bit_depth = 0, color_type = 0;
  png_get_IHDR(s->png, s->info, &h->width, &h->height, &bit_depth, &color_type, nullptr, nullptr,
               nullptr);
  if (bit_depth == 16) png_set_strip_16(s->png);
  if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(s->png);
  if (color_type == PNG_COLOR_TYPE_GRAY && bit_depth < 8) png_set_expand_gray_1_2_4_to_8(s->png);
  if (bit_depth < 8) png_set_packing(s->png);
  if (color_type & PNG_COLOR_MASK_ALPHA) png_set_strip_alpha(s->png);
  h->passes = png_set_interlace_handling(s->png);
  png_read_update_info(s->png, s->info);
  h->channels = png_get_channels(s->png, s->info);
  h->row_bytes = png_get_rowbytes(s->png, s->info);
  return true;
}

bool PngReadRows(PngState* s, const PngHeader* h, unsigned char* out) {
  if (setjmp(png_jmpbuf(s->png))) return false;
  for (int pass = 0; pass < h->passes; ++pass) {
    for (png_uint_32 y = 0; y < h->height; ++y) {
      png_read_row(s->png, out + static_cast<size_t>(y) * h->row_bytes, nullptr);
    }
  }
  png_read_end(s->png, nullptr);  // CRCs and chunks after the image data
  return true;
}

void PngWrite(png_structp png, png_bytep src, png_size_t n) {
  auto* s = static_cast<PngState*>(png_get_io_ptr(png));
  s->out->append(reinterpret_cast<const char*>(src), n);
}

void PngFlush(png_structp) {}

bool PngWriteAll(PngState* s, const Image* image, int level) {
  if (setjmp(png_jmpbuf(s->png))) return false;
  png_set_write_fn(s->png, s, PngWrite, PngFlush);
  png_set_IHDR(s->png, s->info, static_cast<png_uint_32>(image->width()),
               static_cast<png_uint_32>(image->height()), 8,
               image->channels() == 1 ? PNG_COLOR_TYPE_GRAY : PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(s->png, level);
  png_write_info(s->png, s->info);
  for (int y = 0; y < image->height(); ++y) {
    png_write_row(s->png, const_cast<png_bytep>(image->row(y)));
  }
  png_write_end(s->png, nullptr);
  return true;
}

// ---- JPEG ---------------------------------------------------------------------------------

struct JpegError {
  jpeg_error_mgr mgr;
  jmp_buf jump;
  char message[kMessageSize];
  int warnings;
};

void JpegErrorExit(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<JpegError*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->jump, 1);
}

void JpegEmitMessage(j_common_ptr cinfo, int level) {
  // level -1 is a warning: libjpeg reports truncated and corrupt entropy data this way and
  // goes on with grey fill. Keep the first one; the decoder turns it into DATA_LOSS.
  if (level == -1) {
    auto* e = reinterpret_cast<JpegError*>(cinfo->err);
    if (e->warnings++ == 0) (*cinfo->err->format_message)(cinfo, e->message);
  }
}

void JpegSilence(j_common_ptr) {}

struct JpegHeader {
  int width = 0;
  int height = 0;
  int channels = 0;
  bool unsupported = false;
  int color_space = 0;
};

bool JpegReadHeader(jpeg_decompress_struct* d, JpegError* err, const unsigned char* data,
                    size_t size, JpegHeader* h) {
  if (setjmp(err->jump)) return false;
  jpeg_create_decompress(d);
  jpeg_mem_src(d, const_cast<unsigned char*>(data), static_cast<unsigned long>(size));
  jpeg_read_header(d, TRUE);
  h->color_space = d->jpeg_color_space;
  if (d->jpeg_color_space == JCS_GRAYSCALE) {
    d->out_color_space = JCS_GRAYSCALE;
    h->channels = 1;
  } else if (d->jpeg_color_space == JCS_YCbCr || d->jpeg_color_space == JCS_RGB) {
    d->out_color_space = JCS_RGB;
    h->channels = 3;
  } else {
    h->unsupported = true;
    return true;
  }
  jpeg_calc_output_dimensions(d);
  h->width = static_cast<int>(d->output_width);
  h->height = static_cast<int>(d->output_height);
  return true;
}

bool JpegReadRows(jpeg_decompress_struct* d, JpegError* err, unsigned char* out, size_t row_bytes) {
  if (setjmp(err->jump)) return false;
  jpeg_start_decompress(d);
  while (d->output_scanline < d->output_height) {
    JSAMPROW row = out + static_cast<size_t>(d->output_scanline) * row_bytes;
    jpeg_read_scanlines(d, &row, 1);
  }
  jpeg_finish_decompress(d);
  return true;
}

bool JpegWriteAll(jpeg_compress_struct* c, JpegError* err, const Image* image, int quality,
                  unsigned char** buffer, unsigned long* size) {
  if (setjmp(err->jump)) return false;
  jpeg_create_compress(c);
  jpeg_mem_dest(c, buffer, size);
  c->image_width = static_cast<JDIMENSION>(image->width());
  c->image_height = static_cast<JDIMENSION>(image->height());
  c->input_components = image->channels();
  c->in_color_space = image->channels() == 1 ? JCS_GRAYSCALE : JCS_RGB;
  jpeg_set_defaults(c);
  jpeg_set_quality(c, quality, TRUE);
  jpeg_start_compress(c, TRUE);
  while (c->next_scanline < c->image_height) {
    JSAMPROW row = const_cast<JSAMPROW>(image->row(static_cast<int>(c->next_scanline)));
    jpeg_write_scanlines(c, &row, 1);
  }
  jpeg_finish_compress(c);
  return true;
}

void InitJpegError(JpegError* err) {
  jpeg_std_error(&err->mgr);
  err->mgr.error_exit = JpegErrorExit;
  err->mgr.emit_message = JpegEmitMessage;
  err->mgr.output_message = JpegSilence;
  err->message[0] = '\0';
  err->warnings = 0;
}

// ---- PFM ----------------------------------------------------------------------------------

bool HostIsLittleEndian() {
  const uint32_t one = 1;
  unsigned char b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

uint32_t ByteSwap(uint32_t x) {
  return (x >> 24) | ((x >> 8) & 0xff00u) | ((x << 8) & 0xff0000u) | (x << 24);
}

// One whitespace-separated token of the PFM header starting at *pos.
bool NextToken(std::string_view bytes, size_t* pos, std::string* token) {
  while (*pos < bytes.size() && std::isspace(static_cast<unsigned char>(bytes[*pos]))) ++*pos;
  size_t start = *pos;
  while (*pos < bytes.size() && !std::isspace(static_cast<unsigned char>(bytes[*pos]))) ++*pos;
  if (*pos == start || *pos >= bytes.size()) return false;  // a token and its terminator
  token->assign(bytes.substr(start, *pos - start));
  return true;
}

bool ParseInt(const std::string& s, int* out) {
  char* end = nullptr;
  errno = 0;
  long v = std::strtol(s.c_str(), &end, 10);
  if (errno != 0 || end != s.c_str() + s.size() || v < 0 || v > std::numeric_limits<int>::max()) {
    return false;
  }
  *out = static_cast<int>(v);
  return true;
}

// Readers see the old file or the whole new one (temporary file + rename), without the fsync
// of WriteFileAtomic: a dataset writes hundreds of thousands of images, and one that a crash
// cut short is rewritten, not repaired.
Status WriteFileReplacing(const std::string& path, std::string_view data) {
  const std::string tmp = fmt::format("{}.tmp.{}.{:x}", path, ::getpid(),
                                      std::hash<std::thread::id>()(std::this_thread::get_id()));
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) {
    const int e = errno;
    std::string msg = fmt::format("create {}: {}", tmp, std::strerror(e));
    return e == ENOENT ? NotFoundError(std::move(msg)) : InternalError(std::move(msg));
  }
  const bool written = std::fwrite(data.data(), 1, data.size(), f) == data.size();
  const bool closed = std::fclose(f) == 0;
  if (!written || !closed) {
    std::remove(tmp.c_str());
    return InternalError(fmt::format("write {}: {}", tmp, std::strerror(errno)));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string msg = fmt::format("rename to {}: {}", path, std::strerror(errno));
    std::remove(tmp.c_str());
    return InternalError(msg);
  }
  return Status::Ok();
}

}  // namespace

StatusOr<ImageFormat> DetectImageFormat(std::string_view bytes) {
  if (bytes.empty()) return DataLossError("empty image data");
  static constexpr unsigned char kPngSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (bytes.size() >= 8 && std::memcmp(bytes.data(), kPngSig, 8) == 0) return ImageFormat::kPng;
  if (bytes.size() >= 3 && static_cast<unsigned char>(bytes[0]) == 0xff &&
      static_cast<unsigned char>(bytes[1]) == 0xd8 &&
      static_cast<unsigned char>(bytes[2]) == 0xff) {
    return ImageFormat::kJpeg;
  }
  if (bytes.size() >= 2 && bytes[0] == 'P' && (bytes[1] == 'f' || bytes[1] == 'F')) {
    return ImageFormat::kPfm;
  }
  if (bytes.size() < 8 && bytes[0] == static_cast<char>(0x89)) {
    return DataLossError(fmt::format("truncated PNG signature ({} bytes)", bytes.size()));
  }
  return UnimplementedError("unknown image format (neither PNG, JPEG nor PFM signature)");
}

StatusOr<ImageFormat> ImageFormatFromPath(std::string_view path) {
  size_t dot = path.rfind('.');
  std::string ext;
  if (dot != std::string_view::npos) {
    for (char c : path.substr(dot + 1)) ext.push_back(static_cast<char>(std::tolower(c)));
  }
  if (ext == "png") return ImageFormat::kPng;
  if (ext == "jpg" || ext == "jpeg") return ImageFormat::kJpeg;
  if (ext == "pfm") return ImageFormat::kPfm;
  return InvalidArgumentError(
      fmt::format("{}: unknown image extension (expected .png, .jpg, .jpeg or .pfm)", path));
}

StatusOr<Image> DecodePng(std::string_view bytes, int channels) {
  NOCTUA_RETURN_IF_ERROR(CheckRequestedChannels(channels));
  if (bytes.size() < 8 || png_sig_cmp(reinterpret_cast<png_const_bytep>(bytes.data()), 0, 8) != 0) {
    return DataLossError("PNG: bad signature (not a PNG file or truncated)");
  }
  PngState s;
  s.data = reinterpret_cast<const unsigned char*>(bytes.data());
  s.size = bytes.size();
  s.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &s, PngError, PngWarning);
  if (s.png == nullptr) return ResourceExhaustedError("PNG: cannot create read struct");
  s.info = png_create_info_struct(s.png);
  if (s.info == nullptr) {
    png_destroy_read_struct(&s.png, nullptr, nullptr);
    return ResourceExhaustedError("PNG: cannot create info struct");
  }
  // Refuse absurd sizes before libpng allocates anything for them.
  png_set_user_limits(s.png, kMaxImageDimension, kMaxImageDimension);
  PngHeader h;
  Status status;
  StatusOr<Image> result = InternalError("PNG: not decoded");
  if (!PngReadHeader(&s, &h)) {
    status = DataLossError(fmt::format("PNG: {}", s.message));
  } else if (Status size = ValidateImageSize(static_cast<int>(h.width), static_cast<int>(h.height),
                                             h.channels);
             !size.ok()) {
    status = size.WithContext("PNG");
  } else if (h.row_bytes != static_cast<size_t>(h.width) * h.channels) {
    status = InternalError(fmt::format("PNG: unexpected row size {} for {} x {} channels",
                                       h.row_bytes, h.width, h.channels));
  } else {
    Image image(static_cast<int>(h.width), static_cast<int>(h.height), h.channels);
    if (!PngReadRows(&s, &h, image.data())) {
      status = DataLossError(fmt::format("PNG: {}", s.message));
    } else {
      status = ConvertChannels(std::move(image), channels, &result);
    }
  }
  png_destroy_read_struct(&s.png, &s.info, nullptr);
  if (!status.ok()) return status;
  return result;
}

StatusOr<std::string> EncodePng(const Image& image, int compression_level) {
  NOCTUA_RETURN_IF_ERROR(ValidateImageSize(image.width(), image.height(), image.channels()));
  if (compression_level < 0 || compression_level > 9) {
    return InvalidArgumentError(
        fmt::format("PNG compression level must be in [0, 9] (got {})", compression_level));
  }
  std::string out;
  out.reserve(image.size_bytes() / 2 + 1024);
  PngState s;
  s.out = &out;
  s.png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &s, PngError, PngWarning);
  if (s.png == nullptr) return ResourceExhaustedError("PNG: cannot create write struct");
  s.info = png_create_info_struct(s.png);
  if (s.info == nullptr) {
    png_destroy_write_struct(&s.png, nullptr);
    return ResourceExhaustedError("PNG: cannot create info struct");
  }
  const bool ok = PngWriteAll(&s, &image, compression_level);
  png_destroy_write_struct(&s.png, &s.info);
  if (!ok) return InternalError(fmt::format("PNG encode: {}", s.message));
  return out;
}

StatusOr<Image> DecodeJpeg(std::string_view bytes, int channels) {
  NOCTUA_RETURN_IF_ERROR(CheckRequestedChannels(channels));
  if (bytes.size() < 3) return DataLossError("JPEG: truncated (fewer than 3 bytes)");
  jpeg_decompress_struct d;
  std::memset(&d, 0, sizeof(d));
  JpegError err;
  InitJpegError(&err);
  d.err = &err.mgr;
  JpegHeader h;
  Status status;
  StatusOr<Image> result = InternalError("JPEG: not decoded");
  if (!JpegReadHeader(&d, &err, reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(),
                      &h)) {
    status = DataLossError(fmt::format("JPEG: {}", err.message));
  } else if (h.unsupported) {
    status = UnimplementedError(
        fmt::format("JPEG: colour space {} not supported (only grey, YCbCr, RGB)", h.color_space));
  } else if (err.warnings > 0) {
    status = DataLossError(fmt::format("JPEG: {}", err.message));
  } else if (Status size = ValidateImageSize(h.width, h.height, h.channels); !size.ok()) {
    status = size.WithContext("JPEG");
  } else {
    Image image(h.width, h.height, h.channels);
    if (!JpegReadRows(&d, &err, image.data(), image.row_bytes())) {
      status = DataLossError(fmt::format("JPEG: {}", err.message));
    } else if (err.warnings > 0) {
      status = DataLossError(fmt::format("JPEG: {}", err.message));
    } else {
      status = ConvertChannels(std::move(image), channels, &result);
    }
  }
  jpeg_destroy_decompress(&d);
  if (!status.ok()) return status;
  return result;
}

StatusOr<std::string> EncodeJpeg(const Image& image, int quality) {
  NOCTUA_RETURN_IF_ERROR(ValidateImageSize(image.width(), image.height(), image.channels()));
  if (quality < 1 || quality > 100) {
    return InvalidArgumentError(fmt::format("JPEG quality must be in [1, 100] (got {})", quality));
  }
  jpeg_compress_struct c;
  std::memset(&c, 0, sizeof(c));
  JpegError err;
  InitJpegError(&err);
  c.err = &err.mgr;
  unsigned char* buffer = nullptr;
  unsigned long size = 0;
  const bool ok = JpegWriteAll(&c, &err, &image, quality, &buffer, &size);
  jpeg_destroy_compress(&c);
  StatusOr<std::string> out = InternalError(fmt::format("JPEG encode: {}", err.message));
  if (ok && buffer != nullptr) out = std::string(reinterpret_cast<const char*>(buffer), size);
  std::free(buffer);
  return out;
}

StatusOr<Image> DecodeImage(std::string_view bytes, int channels) {
  NOCTUA_ASSIGN_OR_RETURN(ImageFormat format, DetectImageFormat(bytes));
  switch (format) {
    case ImageFormat::kPng:
      return DecodePng(bytes, channels);
    case ImageFormat::kJpeg:
      return DecodeJpeg(bytes, channels);
    case ImageFormat::kPfm:
      break;
  }
  return UnimplementedError("PFM holds float data: use DecodePfm / ReadFloatImageFile");
}

StatusOr<Image> ReadImageFile(const std::string& path, int channels) {
  NOCTUA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  StatusOr<Image> image = DecodeImage(bytes, channels);
  if (!image.ok()) return image.status().WithContext(path);
  return image;
}

Status WriteImageFile(const std::string& path, const Image& image,
                      const ImageWriteOptions& options) {
  NOCTUA_ASSIGN_OR_RETURN(ImageFormat format, ImageFormatFromPath(path));
  StatusOr<std::string> bytes = InvalidArgumentError(
      fmt::format("{}: .pfm holds float images: use WriteFloatImageFile", path));
  if (format == ImageFormat::kPng) bytes = EncodePng(image, options.png_compression_level);
  if (format == ImageFormat::kJpeg) bytes = EncodeJpeg(image, options.jpeg_quality);
  if (!bytes.ok()) return bytes.status().WithContext(path);
  return WriteFileReplacing(path, *bytes);
}

std::string EncodePfm(const FloatImage& image) {
  std::string out = fmt::format("Pf\n{} {}\n-1\n", image.width(), image.height());
  const size_t header = out.size();
  const size_t row_bytes = static_cast<size_t>(image.width()) * sizeof(float);
  out.resize(header + row_bytes * image.height());
  const bool swap = !HostIsLittleEndian();
  for (int y = 0; y < image.height(); ++y) {
    char* dst = &out[header + row_bytes * (image.height() - 1 - y)];  // bottom row first
    if (!swap) {
      std::memcpy(dst, image.row(y), row_bytes);
    } else {
      for (int x = 0; x < image.width(); ++x) {
        uint32_t v;
        std::memcpy(&v, image.row(y) + x, 4);
        v = ByteSwap(v);
        std::memcpy(dst + 4 * x, &v, 4);
      }
    }
  }
  return out;
}

StatusOr<FloatImage> DecodePfm(std::string_view bytes) {
  if (bytes.size() < 2 || bytes[0] != 'P' || (bytes[1] != 'f' && bytes[1] != 'F')) {
    return DataLossError("PFM: bad signature (expected \"Pf\")");
  }
  if (bytes[1] == 'F') return UnimplementedError("PFM: three-channel \"PF\" not supported");
  size_t pos = 2;
  std::string w_text, h_text, scale_text;
  if (!NextToken(bytes, &pos, &w_text) || !NextToken(bytes, &pos, &h_text) ||
      !NextToken(bytes, &pos, &scale_text)) {
    return DataLossError("PFM: truncated header");
  }
  ++pos;  // the single whitespace character that ends the header
  int width = 0, height = 0;
  if (!ParseInt(w_text, &width) || !ParseInt(h_text, &height)) {
    return DataLossError(fmt::format("PFM: bad size \"{}\" x \"{}\"", w_text, h_text));
  }
  NOCTUA_RETURN_IF_ERROR(ValidateImageSize(width, height, 1).WithContext("PFM"));
  char* end = nullptr;
  const double scale = std::strtod(scale_text.c_str(), &end);
  if (end != scale_text.c_str() + scale_text.size() || !(scale != 0) || !std::isfinite(scale)) {
    return DataLossError(fmt::format("PFM: bad scale \"{}\"", scale_text));
  }
  const bool file_little = scale < 0;
  const size_t row_bytes = static_cast<size_t>(width) * sizeof(float);
  const size_t need = row_bytes * height;
  if (bytes.size() - pos < need) {
    return DataLossError(fmt::format("PFM: truncated: {} x {} needs {} data bytes, file has {}",
                                     width, height, need, bytes.size() - pos));
  }
  if (bytes.size() - pos > need) {
    return DataLossError(fmt::format("PFM: {} bytes after the data", bytes.size() - pos - need));
  }
  FloatImage image(width, height);
  const bool swap = file_little != HostIsLittleEndian();
  for (int y = 0; y < height; ++y) {
    const char* src = bytes.data() + pos + row_bytes * (height - 1 - y);
    if (!swap) {
      std::memcpy(image.row(y), src, row_bytes);
    } else {
      for (int x = 0; x < width; ++x) {
        uint32_t v;
        std::memcpy(&v, src + 4 * x, 4);
        v = ByteSwap(v);
        std::memcpy(image.row(y) + x, &v, 4);
      }
    }
  }
  return image;
}

StatusOr<FloatImage> ReadFloatImageFile(const std::string& path) {
  NOCTUA_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  StatusOr<FloatImage> image = DecodePfm(bytes);
  if (!image.ok()) return image.status().WithContext(path);
  return image;
}

Status WriteFloatImageFile(const std::string& path, const FloatImage& image) {
  NOCTUA_RETURN_IF_ERROR(ValidateImageSize(image.width(), image.height(), 1).WithContext(path));
  return WriteFileReplacing(path, EncodePfm(image));
}

}  // namespace noctua
