// Writes the seed corpus of localize_request_fuzzer into the directory given as argv[1]: small
// valid requests (PNG, JPEG and raw images, a keyframe id, RANSAC options) and images, each with
// the fuzzer's mode byte in front, so fuzzing starts from inputs that reach deep into the
// decoders instead of from nothing.
#include <cstdio>
#include <random>
#include <string>

#include "core/data/image_codec.h"
#include "core/util/files.h"
#include "proto/convert/geometry_convert.h"
#include "proto/convert/localization_convert.h"

namespace {

using namespace noctua;

Image Noise(int w, int h, int channels, uint32_t seed) {
  Image image(w, h, channels);
  std::mt19937 rng(seed);
  for (size_t i = 0; i < image.size_bytes(); ++i) image.data()[i] = static_cast<uint8_t>(rng());
  return image;
}

void SetPair(int kind, uint32_t seed, v1::StereoPair* pair) {
  StereoCalibration c;
  c.fu = c.fv = 100;
  c.cu = 7.5;
  c.cv = 7.5;
  c.baseline = 0.4;
  StereoFrame f{Noise(16, 16, kind == 2 ? 3 : 1, seed), Noise(16, 16, kind == 2 ? 3 : 1, seed + 1),
                c};
  if (kind == 0) {
    EncodeStereoPairRaw(f, pair);
  } else if (kind == 1) {
    pair->mutable_left()->set_encoded(*EncodePng(f.left));
    pair->mutable_right()->set_encoded(*EncodePng(f.right));
    ToProto(c, pair->mutable_calibration());
  } else {
    pair->mutable_left()->set_encoded(*EncodeJpeg(f.left, 80));
    pair->mutable_right()->set_encoded(*EncodeJpeg(f.right, 80));
    ToProto(c, pair->mutable_calibration());
  }
}

bool Write(const std::string& dir, const std::string& name, char mode, const std::string& body) {
  Status s = WriteFileAtomic(dir + "/" + name, std::string(1, mode) + body);
  if (!s.ok()) std::fprintf(stderr, "%s\n", s.ToString().c_str());
  return s.ok();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s CORPUS_DIR\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  if (!MakeDirectories(dir).ok()) return 1;
  bool ok = true;
  for (int kind = 0; kind < 3; ++kind) {
    v1::LocalizePairRequest r;
    SetPair(kind, 1, r.mutable_source());
    SetPair(kind, 3, r.mutable_target());
    if (kind == 1) {
      r.mutable_ransac()->mutable_iterations()->set_value(30);
      r.mutable_ransac()->mutable_inlier_threshold()->set_value(0.5);
    }
    ok &= Write(dir, "request_" + std::to_string(kind), '\0', r.SerializeAsString());
  }
  v1::LocalizePairRequest by_id;
  by_id.set_source_keyframe_id("kf-0123456789abcdef0123456789abcdef");
  SetPair(1, 5, by_id.mutable_target());
  ok &= Write(dir, "request_keyframe", '\0', by_id.SerializeAsString());
  const Image grey = Noise(16, 16, 1, 9), rgb = Noise(16, 8, 3, 10);
  ok &= Write(dir, "image_png_grey", '\1', *EncodePng(grey));
  ok &= Write(dir, "image_jpeg_rgb", '\1', *EncodeJpeg(rgb));
  ok &= Write(dir, "peek_png_rgb", '\2', *EncodePng(rgb));
  ok &= Write(dir, "peek_jpeg_grey", '\2', *EncodeJpeg(grey));
  std::printf("seeds written to %s\n", dir.c_str());
  return ok ? 0 : 1;
}
