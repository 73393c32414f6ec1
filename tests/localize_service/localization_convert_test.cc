// Request decoding and validation (proto/convert/localization_convert.h): every malformed
// input is INVALID_ARGUMENT naming its field, checked before pixels are allocated; good inputs
// decode to exactly the pixels sent; responses carry the pose three ways that agree and a
// vehicle-frame pose computed independently here.
#include "proto/convert/localization_convert.h"

#include <cmath>
#include <cstring>
#include <random>

#include <gtest/gtest.h>

#include "core/data/image_codec.h"
#include "proto/convert/geometry_convert.h"

namespace noctua {
namespace {

constexpr double kPi = 3.14159265358979323846;

Image Noise(int w, int h, int channels, uint32_t seed) {
  Image image(w, h, channels);
  std::mt19937 rng(seed);
  for (size_t i = 0; i < image.size_bytes(); ++i) image.data()[i] = static_cast<uint8_t>(rng());
  return image;
}

StereoCalibration Calib() {
  StereoCalibration c;
  c.fu = c.fv = 100;
  c.cu = 63.5;
  c.cv = 47.5;
  c.baseline = 0.4;
  return c;
}

void SetPng(const Image& image, v1::Image* msg) { msg->set_encoded(*EncodePng(image)); }

void SetPair(int w, int h, uint32_t seed, v1::StereoPair* msg) {
  SetPng(Noise(w, h, 1, seed), msg->mutable_left());
  SetPng(Noise(w, h, 1, seed + 1), msg->mutable_right());
  ToProto(Calib(), msg->mutable_calibration());
}

v1::LocalizePairRequest GoodRequest(int w = 64, int h = 48) {
  v1::LocalizePairRequest r;
  SetPair(w, h, 1, r.mutable_source());
  SetPair(w, h, 3, r.mutable_target());
  return r;
}

LocalizationLimits Limits() {
  LocalizationLimits l;
  l.max_width = 256;
  l.max_height = 256;
  l.max_image_bytes = 256 * 1024;
  l.size_multiple = 16;
  return l;
}

// Decodes and expects INVALID_ARGUMENT whose message starts with `prefix` and contains `part`.
void ExpectInvalid(const v1::LocalizePairRequest& r, const std::string& prefix,
                   const std::string& part = "", const LocalizationLimits& limits = Limits()) {
  StatusOr<DecodedLocalizeRequest> d = DecodeLocalizeRequest(r, limits, RansacOptions{});
  ASSERT_FALSE(d.ok()) << "expected an error starting with " << prefix;
  EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument) << d.status();
  EXPECT_EQ(d.status().message().rfind(prefix, 0), 0u) << d.status();
  EXPECT_NE(d.status().message().find(part), std::string::npos) << d.status();
}

TEST(LocalizationConvertTest, GoodRequestDecodesToTheExactPixels) {
  const Image left = Noise(64, 48, 3, 7), right = Noise(64, 48, 3, 8);
  v1::LocalizePairRequest r = GoodRequest();
  SetPng(left, r.mutable_target()->mutable_left());
  // The right image as raw pixels: both forms in one pair.
  v1::RawImage* raw = r.mutable_target()->mutable_right()->mutable_raw();
  raw->set_width(64);
  raw->set_height(48);
  raw->set_channels(3);
  raw->set_pixels(reinterpret_cast<const char*>(right.data()), right.size_bytes());
  StatusOr<DecodedLocalizeRequest> d = DecodeLocalizeRequest(r, Limits(), RansacOptions{});
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_TRUE(d->source.has_value());
  EXPECT_EQ(d->target.left, left);
  EXPECT_EQ(d->target.right, right);
  EXPECT_EQ(d->source->left, Noise(64, 48, 1, 1));
  EXPECT_EQ(d->target.calibration.cu, 63.5);
  EXPECT_EQ(d->ransac.iterations, RansacOptions{}.iterations);
  EXPECT_GE(d->decode_ms, 0.0);
}

TEST(LocalizationConvertTest, EveryBadInputNamesItsField) {
  {
    v1::LocalizePairRequest r = GoodRequest();
    r.clear_source();
    ExpectInvalid(r, "source: required");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    r.clear_target();
    ExpectInvalid(r, "target: required");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    r.mutable_target()->clear_left();
    ExpectInvalid(r, "target.left: required");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    r.mutable_target()->mutable_left()->set_encoded("");
    ExpectInvalid(r, "target.left: image is empty");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    r.mutable_source()->mutable_right()->Clear();
    ExpectInvalid(r, "source.right: image is empty");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    r.mutable_target()->mutable_left()->set_encoded("hello, not an image");
    ExpectInvalid(r, "target.left: not a PNG or JPEG image");
  }
  {
    // A PNG cut in the middle of its pixel data.
    v1::LocalizePairRequest r = GoodRequest();
    const std::string png = *EncodePng(Noise(64, 48, 1, 9));
    r.mutable_target()->mutable_right()->set_encoded(png.substr(0, png.size() / 2));
    ExpectInvalid(r, "target.right: corrupt PNG");
  }
  {
    // A PNG with a flipped byte in its image data (CRC mismatch).
    v1::LocalizePairRequest r = GoodRequest();
    std::string png = *EncodePng(Noise(64, 48, 1, 9));
    png[png.size() / 2] ^= 0x5a;
    r.mutable_target()->mutable_right()->set_encoded(png);
    ExpectInvalid(r, "target.right: corrupt PNG");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    const std::string jpeg = *EncodeJpeg(Noise(64, 48, 3, 9));
    r.mutable_source()->mutable_left()->set_encoded(jpeg.substr(0, 200));
    ExpectInvalid(r, "source.left: corrupt JPEG");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    SetPng(Noise(32, 48, 1, 5), r.mutable_target()->mutable_right());
    ExpectInvalid(r, "target.right: 32 x 48 differs from target.left's 64 x 48");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    SetPair(32, 32, 5, r.mutable_target());
    ExpectInvalid(r, "target: 32 x 32 differs from source's 64 x 48");
  }
  {
    v1::LocalizePairRequest r = GoodRequest(72, 48);
    ExpectInvalid(r, "source.left: 72 x 48 is not a multiple of 16");
  }
  {
    LocalizationLimits small = Limits();
    small.max_width = 32;
    ExpectInvalid(GoodRequest(), "source.left: 64 x 48 exceeds the size limit of 32 x 256", "",
                  small);
  }
  {
    LocalizationLimits small = Limits();
    small.max_image_bytes = 1024;  // the noise PNGs are ~3 KB
    ExpectInvalid(GoodRequest(), "source.left:", "exceed the limit", small);
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    v1::RawImage* raw = r.mutable_target()->mutable_left()->mutable_raw();
    raw->set_width(64);
    raw->set_height(48);
    raw->set_channels(1);
    raw->set_pixels(std::string(64 * 48 - 1, '\0'));
    ExpectInvalid(r, "target.left.raw.pixels: 3071 bytes, expected");
    raw->set_channels(2);
    ExpectInvalid(r, "target.left.raw.channels: must be 1 (grey) or 3 (RGB)");
    raw->set_channels(1);
    raw->set_width(-4);
    ExpectInvalid(r, "target.left.raw: image is empty");
    raw->set_width(100000);
    ExpectInvalid(r, "target.left.raw: 100000 x 48 exceeds the size limit");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    r.mutable_target()->clear_calibration();
    ExpectInvalid(r, "target.calibration: required");
  }
  const std::pair<std::function<void(v1::StereoCalibration*)>, std::string> bad_calibrations[] = {
      {[](v1::StereoCalibration* c) { c->set_fu(std::nan("")); }, "source.calibration.fu"},
      {[](v1::StereoCalibration* c) { c->set_fv(0); }, "source.calibration.fv"},
      {[](v1::StereoCalibration* c) { c->set_cu(INFINITY); }, "source.calibration.cu"},
      {[](v1::StereoCalibration* c) { c->set_cv(-1); }, "source.calibration.cv"},
      {[](v1::StereoCalibration* c) { c->set_baseline(-0.4); }, "source.calibration.baseline"},
  };
  for (const auto& [mutate, field] : bad_calibrations) {
    v1::LocalizePairRequest r = GoodRequest();
    mutate(r.mutable_source()->mutable_calibration());
    ExpectInvalid(r, field + ":");
  }
  {
    v1::LocalizePairRequest r = GoodRequest();
    r.mutable_ransac()->mutable_sample_size()->set_value(2);
    ExpectInvalid(r, "ransac.sample_size: must be >= 3");
    r = GoodRequest();
    r.mutable_ransac()->mutable_max_iterations()->set_value(1000000);
    ExpectInvalid(r, "ransac.max_iterations: must be <= 10000");
    r = GoodRequest();
    r.mutable_ransac()->mutable_inlier_threshold()->set_value(std::nan(""));
    ExpectInvalid(r, "ransac.inlier_threshold");
  }
  for (const std::string id : {"", "kf-123", "kf-0123456789abcdef0123456789ABCDEF", "../etc"}) {
    v1::LocalizePairRequest r = GoodRequest();
    r.set_source_keyframe_id(id);
    ExpectInvalid(r, "source_keyframe_id: '");
  }
}

TEST(LocalizationConvertTest, HugeHeadersAreRefusedBeforeDecoding) {
  // A real 16 x 16 PNG whose IHDR is rewritten to claim 30000 x 30000 (with a fixed CRC it
  // would decode into gigabytes): refused from the header alone.
  std::string png = *EncodePng(Noise(16, 16, 1, 2));
  const unsigned char big[8] = {0, 0, 0x75, 0x30, 0, 0, 0x75, 0x30};
  std::memcpy(&png[16], big, 8);
  v1::LocalizePairRequest r = GoodRequest();
  r.mutable_target()->mutable_left()->set_encoded(png);
  ExpectInvalid(r, "target.left: 30000 x 30000 exceeds the size limit of 256 x 256");

  std::string jpeg = *EncodeJpeg(Noise(16, 16, 1, 2));
  StatusOr<ImageHeaderSize> size = PeekImageSize(jpeg, "x");
  ASSERT_TRUE(size.ok()) << size.status();
  // Find the SOF0 segment and make it claim 60000 x 50000.
  const size_t sof = jpeg.find("\xFF\xC0");
  ASSERT_NE(sof, std::string::npos);
  jpeg[sof + 5] = static_cast<char>(0xC3);
  jpeg[sof + 6] = 0x50;
  jpeg[sof + 7] = static_cast<char>(0xEA);
  jpeg[sof + 8] = 0x60;
  r.mutable_target()->mutable_left()->set_encoded(jpeg);
  ExpectInvalid(r, "target.left: 60000 x 50000 exceeds the size limit");
}

TEST(LocalizationConvertTest, PeekedSizesAgreeWithTheDecoder) {
  for (const auto& [w, h, c] : {std::tuple{1, 1, 1}, {17, 5, 3}, {128, 96, 1}, {300, 7, 3}}) {
    const Image image = Noise(w, h, c, static_cast<uint32_t>(w * h));
    for (const std::string& bytes : {*EncodePng(image), *EncodeJpeg(image)}) {
      StatusOr<ImageHeaderSize> size = PeekImageSize(bytes, "img");
      ASSERT_TRUE(size.ok()) << size.status();
      StatusOr<Image> decoded = DecodeImage(bytes);
      ASSERT_TRUE(decoded.ok());
      EXPECT_EQ(size->width, decoded->width());
      EXPECT_EQ(size->height, decoded->height());
    }
  }
  EXPECT_EQ(PeekImageSize("\x89PNG\r\n\x1a\n", "f").status().message(),
            "f: corrupt PNG: truncated header (8 bytes)");
  EXPECT_FALSE(PeekImageSize("\xFF\xD8\xFF\xD9", "f").ok());
}

TEST(LocalizationConvertTest, GreyAndColourHalvesOfAPairAreBothMadeRgb) {
  v1::StereoPair pair;
  SetPng(Noise(32, 32, 1, 1), pair.mutable_left());
  SetPng(Noise(32, 32, 3, 2), pair.mutable_right());
  ToProto(Calib(), pair.mutable_calibration());
  StatusOr<StereoFrame> f = DecodeStereoPair(pair, Limits(), "keyframe");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->left.channels(), 3);
  EXPECT_EQ(f->right.channels(), 3);
  EXPECT_EQ(f->left, ToRgb(Noise(32, 32, 1, 1)));
}

TEST(LocalizationConvertTest, RansacFieldsOverrideOnlyWhatIsSet) {
  RansacOptions defaults;
  defaults.inlier_threshold = 0.5;
  v1::RansacOptions msg;
  msg.mutable_iterations()->set_value(800);  // above the default cap: the cap follows
  msg.mutable_adaptive()->set_value(false);
  msg.mutable_seed()->set_value(42);
  StatusOr<RansacOptions> o = DecodeRansacOptions(msg, defaults, Limits());
  ASSERT_TRUE(o.ok()) << o.status();
  EXPECT_EQ(o->iterations, 800);
  EXPECT_EQ(o->max_iterations, 800);
  EXPECT_FALSE(o->adaptive);
  EXPECT_EQ(o->seed, 42);
  EXPECT_EQ(o->inlier_threshold, 0.5);
  EXPECT_EQ(o->sample_size, defaults.sample_size);

  // Encoding every field and decoding over other defaults gives the options back.
  RansacOptions all;
  all.iterations = 20;
  all.sample_size = 5;
  all.inlier_threshold = 0.25;
  all.early_exit_ratio = 0.9;
  all.min_inliers = 9;
  all.adaptive = false;
  all.confidence = 0.99;
  all.max_iterations = 40;
  all.local_refinement = false;
  all.refit_rounds = 3;
  all.seed = 7;
  all.inlier_metric = "euclidean";
  all.inlier_threshold_px = 3.5;
  all.refine_reprojection = false;
  all.max_translation_sigma = 0.2;
  v1::RansacOptions full;
  EncodeRansacOptions(all, &full);
  StatusOr<RansacOptions> back = DecodeRansacOptions(full, RansacOptions{}, Limits());
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->sample_size, 5);
  EXPECT_EQ(back->inlier_threshold, 0.25);
  EXPECT_EQ(back->inlier_metric, "euclidean");
  EXPECT_EQ(back->inlier_threshold_px, 3.5);
  EXPECT_FALSE(back->refine_reprojection);
  EXPECT_EQ(back->max_translation_sigma, 0.2);
  EXPECT_EQ(back->early_exit_ratio, 0.9);
  EXPECT_EQ(back->min_inliers, 9);
  EXPECT_EQ(back->confidence, 0.99);
  EXPECT_EQ(back->max_iterations, 40);
  EXPECT_FALSE(back->local_refinement);
  EXPECT_EQ(back->refit_rounds, 3);
  EXPECT_EQ(back->seed, 7);
}

TEST(LocalizationConvertTest, ResponseCarriesThePoseThreeWaysAndInTheVehicleFrame) {
  LocalizationResult result;
  result.outcome = RansacOutcome::kSuccess;
  const SE3 T(RotationFromRollPitchYaw(0.02, -0.05, 0.3), Eigen::Vector3d(0.4, -0.1, 1.2));
  result.T_target_source = RelativePose(T);
  result.inliers = 40;
  result.candidates = 64;
  result.method = "sift";
  result.model_version = "sift@builtin";
  result.source_points = {{1, 2}, {3, 4}};
  result.target_points = {{5, 6}, {7, 8}};
  result.inlier_mask = {1, 0};
  StageTimings t;
  t.decode_ms = 1;
  t.disparity_ms = 2;
  t.networks_ms = 3;
  t.matching_ms = 4;
  t.ransac_ms = 5;
  const CameraMounting mounting = CameraMounting::InTheDark();
  v1::LocalizePairResponse msg;
  EncodeLocalizeResponse(result, t, 0.5, true, true, mounting, &msg);

  EXPECT_EQ(msg.outcome(), v1::OUTCOME_LOCALIZED);
  EXPECT_EQ(msg.outcome_name(), "localized");
  ASSERT_EQ(msg.t_target_source().matrix_size(), 16);
  const Eigen::Matrix4d M = T.Matrix();
  for (int i = 0; i < 16; ++i) EXPECT_EQ(msg.t_target_source().matrix(i), M(i / 4, i % 4));
  for (int i = 0; i < 3; ++i) EXPECT_EQ(msg.t_target_source().translation(i), M(i, 3));
  const Eigen::Quaterniond q(msg.t_target_source().quaternion(0),
                             msg.t_target_source().quaternion(1),
                             msg.t_target_source().quaternion(2),
                             msg.t_target_source().quaternion(3));
  EXPECT_LT((q.toRotationMatrix() - T.rotation()).norm(), 1e-12);

  // The vehicle pose, computed here with plain 4 x 4 matrices.
  Eigen::Matrix4d Tsv;
  for (int i = 0; i < 16; ++i) Tsv(i / 4, i % 4) = mounting.T_sv().Matrix()(i / 4, i % 4);
  const Eigen::Matrix4d Tv = Tsv.inverse() * M * Tsv;
  EXPECT_NEAR(msg.vehicle().x(), Tv(0, 3), 1e-12);
  EXPECT_NEAR(msg.vehicle().y(), Tv(1, 3), 1e-12);
  EXPECT_NEAR(msg.vehicle().yaw(), std::atan2(Tv(1, 0), Tv(0, 0)), 1e-12);
  // With the identity mounting, the vehicle pose is the camera pose: yaw = 0.3 exactly.
  v1::LocalizePairResponse plain;
  EncodeLocalizeResponse(result, t, 0, false, false, CameraMounting(SE3()), &plain);
  EXPECT_NEAR(plain.vehicle().yaw(), 0.3, 1e-12);
  EXPECT_EQ(plain.matches_size(), 0);

  EXPECT_EQ(msg.inliers(), 40);
  EXPECT_EQ(msg.candidates(), 64);
  EXPECT_DOUBLE_EQ(msg.inlier_ratio(), 40.0 / 64.0);
  EXPECT_DOUBLE_EQ(msg.timings().total_ms(), 15.5);
  EXPECT_TRUE(msg.source_cached());
  ASSERT_EQ(msg.matches_size(), 2);
  EXPECT_TRUE(msg.matches(0).inlier());
  EXPECT_FALSE(msg.matches(1).inlier());
  EXPECT_EQ(msg.matches(1).target_v(), 8);

  StatusOr<LocalizationResult> back = DecodeLocalizeResponse(msg);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_LT((back->T_target_source.se3().Matrix() - M).norm(), 1e-9);
  EXPECT_EQ(back->inliers, 40);
  EXPECT_EQ(back->model_version, "sift@builtin");
  EXPECT_EQ(back->inlier_mask, result.inlier_mask);

  // Each failure outcome has its own value and name.
  for (RansacOutcome o : {RansacOutcome::kTooFewPoints, RansacOutcome::kDegenerate,
                          RansacOutcome::kTooFewInliers, RansacOutcome::kPoorlyConstrained}) {
    result.outcome = o;
    EncodeLocalizeResponse(result, t, 0, false, false, mounting, &msg);
    EXPECT_EQ(*FromProto(msg.outcome(), "outcome"), o);
    EXPECT_EQ(msg.outcome_name(), RansacOutcomeName(o));
  }
  msg.set_outcome(v1::OUTCOME_UNSPECIFIED);
  EXPECT_FALSE(DecodeLocalizeResponse(msg).ok());
}

TEST(LocalizationConvertTest, LimitsAndTheMessageSizeTheyNeed) {
  LocalizationLimits l;
  EXPECT_TRUE(l.Validate().ok());
  EXPECT_EQ(l.MaxMessageBytes(), 4 * l.max_image_bytes + (1 << 20));
  // Between the library default (4 MB) and the 2 GB wire limit.
  EXPECT_GT(l.MaxMessageBytes(), 4 * 1000 * 1000);
  EXPECT_LT(l.MaxMessageBytes(), int64_t{1} << 31);
  l.max_image_bytes = int64_t{1} << 30;
  EXPECT_EQ(l.Validate().message().rfind("max_image_bytes", 0), 0u);
  l = LocalizationLimits{};
  l.size_multiple = 0;
  EXPECT_FALSE(l.Validate().ok());
  (void)kPi;
}

}  // namespace
}  // namespace noctua
