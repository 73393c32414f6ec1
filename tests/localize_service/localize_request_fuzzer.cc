// libFuzzer target for LocalizePair request decoding and validation
// (proto/convert/localization_convert.h), built with clang, ASan and UBSan by
// tools/fuzz-localize.sh. The first input byte picks what the rest is:
//   0  a serialized LocalizePairRequest (the wire format, as the server receives it);
//   1  the bytes of one image, placed as target.left of an otherwise valid request;
//   2  the bytes of one image, peeked and decoded on their own.
// Besides "no crash, no sanitizer report", it checks the decoder's promises and traps when one
// breaks: nothing over the limits is ever accepted, and an accepted request is consistent.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "core/data/image_codec.h"
#include "proto/convert/geometry_convert.h"
#include "proto/convert/localization_convert.h"

namespace {

using namespace noctua;

LocalizationLimits FuzzLimits() {
  LocalizationLimits l;
  l.max_width = 256;
  l.max_height = 256;
  l.max_image_bytes = 256 * 1024;
  l.size_multiple = 8;
  return l;
}

void Check(bool ok) {
  if (!ok) __builtin_trap();
}

void CheckImage(const Image& image, const LocalizationLimits& limits) {
  Check(image.width() >= 1 && image.height() >= 1);
  Check(image.width() <= limits.max_width && image.height() <= limits.max_height);
  Check(image.channels() == 1 || image.channels() == 3);
  Check(image.size_bytes() ==
        static_cast<size_t>(image.width()) * image.height() * image.channels());
}

void CheckFrame(const StereoFrame& f, const LocalizationLimits& limits) {
  CheckImage(f.left, limits);
  CheckImage(f.right, limits);
  Check(f.left.width() == f.right.width() && f.left.height() == f.right.height());
  Check(f.left.channels() == f.right.channels());
  Check(f.left.width() % limits.size_multiple == 0 && f.left.height() % limits.size_multiple == 0);
  Check(f.calibration.Validate().ok());
}

void DecodeAndCheck(const v1::LocalizePairRequest& request) {
  const LocalizationLimits limits = FuzzLimits();
  StatusOr<DecodedLocalizeRequest> d = DecodeLocalizeRequest(request, limits, RansacOptions{});
  if (!d.ok()) {
    // Every refusal is INVALID_ARGUMENT with a field path in front.
    Check(d.status().code() == StatusCode::kInvalidArgument);
    Check(d.status().message().find(':') != std::string::npos);
    return;
  }
  CheckFrame(d->target, limits);
  if (d->source) {
    CheckFrame(*d->source, limits);
    Check(d->source->left.width() == d->target.left.width());
    Check(d->source->left.height() == d->target.left.height());
  } else {
    Check(CheckKeyframeIdSyntax(d->source_keyframe_id, "x").ok());
  }
  Check(d->ransac.Validate().ok());
  Check(d->ransac.max_iterations <= limits.max_ransac_iterations);
}

v1::LocalizePairRequest Template() {
  v1::LocalizePairRequest r;
  StereoCalibration c;
  c.fu = c.fv = 100;
  c.cu = 7.5;
  c.cv = 7.5;
  c.baseline = 0.4;
  for (v1::StereoPair* pair : {r.mutable_source(), r.mutable_target()}) {
    for (v1::Image* image : {pair->mutable_left(), pair->mutable_right()}) {
      v1::RawImage* raw = image->mutable_raw();
      raw->set_width(16);
      raw->set_height(16);
      raw->set_channels(1);
      raw->set_pixels(std::string(256, '\x80'));
    }
    ToProto(c, pair->mutable_calibration());
  }
  return r;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string_view rest(reinterpret_cast<const char*>(data) + 1, size - 1);
  switch (data[0] % 3) {
    case 0: {
      v1::LocalizePairRequest request;
      if (request.ParseFromArray(rest.data(), static_cast<int>(rest.size()))) {
        DecodeAndCheck(request);
      }
      break;
    }
    case 1: {
      static const v1::LocalizePairRequest base = Template();
      v1::LocalizePairRequest request = base;
      request.mutable_target()->mutable_left()->set_encoded(std::string(rest));
      DecodeAndCheck(request);
      break;
    }
    default: {
      const LocalizationLimits limits = FuzzLimits();
      StatusOr<ImageHeaderSize> peeked = PeekImageSize(rest, "image");
      v1::Image msg;
      msg.set_encoded(std::string(rest));
      StatusOr<Image> image = DecodeImageProto(msg, limits, "image");
      if (image.ok()) {
        CheckImage(*image, limits);
        // What was decoded is what the header said.
        Check(peeked.ok() && peeked->width == image->width() && peeked->height == image->height());
      } else {
        Check(image.status().code() == StatusCode::kInvalidArgument);
      }
      break;
    }
  }
  return 0;
}
