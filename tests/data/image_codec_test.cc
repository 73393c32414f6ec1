#include "core/data/image_codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <random>

#include "core/util/files.h"
#include "tests/data/test_dataset.h"

namespace noctua {
namespace {

Image RandomImage(int w, int h, int c, uint64_t seed) {
  Image im(w, h, c);
  std::mt19937_64 rng(seed);
  for (size_t i = 0; i < im.size_bytes(); ++i) im.data()[i] = static_cast<uint8_t>(rng());
  return im;
}

// A smooth image (JPEG's good case): sums of low-frequency sinusoids.
Image SmoothImage(int w, int h, int c) {
  Image im(w, h, c);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int k = 0; k < c; ++k) {
        const double v = 128 + 60 * std::sin(0.11 * x + k) + 50 * std::cos(0.07 * y - 2 * k);
        im.at(x, y, k) = static_cast<uint8_t>(std::lround(std::clamp(v, 0.0, 255.0)));
      }
    }
  }
  return im;
}

double Psnr(const Image& a, const Image& b) {
  double se = 0;
  for (size_t i = 0; i < a.size_bytes(); ++i) {
    const double d = double(a.data()[i]) - b.data()[i];
    se += d * d;
  }
  return 10 * std::log10(255.0 * 255.0 / (se / a.size_bytes()));
}

TEST(PngTest, RoundTripIsExactForGreyAndRgbAtEveryLevel) {
  for (int channels : {1, 3}) {
    for (auto [w, h] : {std::pair{1, 1}, {37, 23}, {128, 96}}) {
      for (int level : {0, 3, 9}) {
        const Image im = RandomImage(w, h, channels, w * 100 + level);
        StatusOr<std::string> png = EncodePng(im, level);
        ASSERT_TRUE(png.ok()) << png.status();
        StatusOr<Image> back = DecodePng(*png);
        ASSERT_TRUE(back.ok()) << back.status();
        EXPECT_EQ(*back, im) << w << "x" << h << "x" << channels << " level " << level;
        EXPECT_EQ(*DetectImageFormat(*png), ImageFormat::kPng);
      }
    }
  }
}

TEST(PngTest, ChannelConversionMatchesOpenCv) {
  const Image rgb = RandomImage(40, 30, 3, 7);
  StatusOr<Image> grey = DecodeImage(*EncodePng(rgb), 1);
  ASSERT_TRUE(grey.ok()) << grey.status();
  ASSERT_EQ(grey->channels(), 1);
  cv::Mat src(30, 40, CV_8UC3, const_cast<uint8_t*>(rgb.data())), dst;
  cv::cvtColor(src, dst, cv::COLOR_RGB2GRAY);
  int mismatches = 0;
  for (int y = 0; y < 30; ++y) {
    for (int x = 0; x < 40; ++x) mismatches += dst.at<uint8_t>(y, x) != grey->at(x, y);
  }
  EXPECT_EQ(mismatches, 0);
  // Grey to RGB repeats the value.
  StatusOr<Image> rgb3 = DecodeImage(*EncodePng(*grey), 3);
  ASSERT_TRUE(rgb3.ok());
  for (int c = 0; c < 3; ++c) EXPECT_EQ(rgb3->at(5, 7, c), grey->at(5, 7));
}

TEST(PngTest, CorruptAndTruncatedDataGiveDataLoss) {
  const Image im = RandomImage(32, 24, 3, 3);
  std::string png = *EncodePng(im);
  // A flipped byte inside the image data breaks the IDAT CRC.
  std::string corrupt = png;
  corrupt[corrupt.size() / 2] ^= 0x5a;
  StatusOr<Image> a = DecodePng(corrupt);
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kDataLoss) << a.status();
  EXPECT_NE(a.status().message().find("PNG"), std::string::npos) << a.status();

  StatusOr<Image> b = DecodePng(png.substr(0, png.size() - 20));
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(b.status().message().find("truncated"), std::string::npos) << b.status();

  StatusOr<Image> c = DecodeImage(std::string("GIF89a......"));
  EXPECT_EQ(c.status().code(), StatusCode::kUnimplemented) << c.status();
  EXPECT_EQ(DecodeImage("").status().code(), StatusCode::kDataLoss);
}

TEST(PngTest, CorruptFileErrorNamesThePath) {
  const std::string dir = testing_data::MakeTempDir("codec");
  const std::string path = dir + "/broken.png";
  std::string png = *EncodePng(RandomImage(16, 16, 3, 1));
  png[png.size() / 2] ^= 0x01;
  ASSERT_TRUE(WriteFileAtomic(path, png).ok());
  StatusOr<Image> im = ReadImageFile(path);
  ASSERT_FALSE(im.ok());
  EXPECT_EQ(im.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(im.status().message().rfind(path + ": PNG: ", 0), 0u) << im.status();
  StatusOr<Image> missing = ReadImageFile(dir + "/none.png");
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find(dir + "/none.png"), std::string::npos);
}

TEST(JpegTest, RoundTripIsCloseAndKeepsLayout) {
  for (int channels : {1, 3}) {
    const Image im = SmoothImage(64, 48, channels);
    StatusOr<std::string> jpg = EncodeJpeg(im, 95);
    ASSERT_TRUE(jpg.ok()) << jpg.status();
    EXPECT_EQ(*DetectImageFormat(*jpg), ImageFormat::kJpeg);
    StatusOr<Image> back = DecodeImage(*jpg);
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->width(), 64);
    ASSERT_EQ(back->height(), 48);
    ASSERT_EQ(back->channels(), channels);
    EXPECT_GT(Psnr(im, *back), 38.0);
    // Lower quality is measurably worse (the quality argument reaches the encoder).
    StatusOr<Image> low = DecodeImage(*EncodeJpeg(im, 10));
    ASSERT_TRUE(low.ok());
    EXPECT_LT(Psnr(im, *low), Psnr(im, *back) - 3);
  }
  EXPECT_EQ(EncodeJpeg(SmoothImage(8, 8, 3), 0).status().code(), StatusCode::kInvalidArgument);
}

TEST(JpegTest, TruncatedAndCorruptDataGiveDataLoss) {
  const std::string jpg = *EncodeJpeg(SmoothImage(64, 48, 3), 90);
  StatusOr<Image> a = DecodeJpeg(jpg.substr(0, jpg.size() / 2));
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kDataLoss) << a.status();
  StatusOr<Image> b = DecodeJpeg(jpg.substr(0, 40));  // inside the header
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), StatusCode::kDataLoss) << b.status();
}

TEST(PfmTest, RoundTripIsBitExactIncludingSpecialValues) {
  FloatImage im(5, 3);
  const float special[] = {
      std::numeric_limits<float>::infinity(),  -0.0f,  std::numeric_limits<float>::denorm_min(),
      std::numeric_limits<float>::quiet_NaN(), 1e-30f, 3.14159274f};
  std::mt19937 rng(2);
  for (size_t i = 0; i < im.size(); ++i) {
    im.data()[i] = i < 6 ? special[i] : std::uniform_real_distribution<float>(-1e6, 1e6)(rng);
  }
  const std::string dir = testing_data::MakeTempDir("pfm");
  ASSERT_TRUE(WriteFloatImageFile(dir + "/a.pfm", im).ok());
  StatusOr<FloatImage> back = ReadFloatImageFile(dir + "/a.pfm");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, im);
}

TEST(PfmTest, DecodesTheStandardLayoutBottomRowFirst) {
  // Hand-made 2 x 2 little-endian PFM: data rows from the bottom up.
  std::string bytes = "Pf\n2 2\n-1.0\n";
  const float data[4] = {10, 11, 20, 21};  // bottom row (y = 1) first, then y = 0
  bytes.append(reinterpret_cast<const char*>(data), sizeof(data));
  StatusOr<FloatImage> im = DecodePfm(bytes);
  ASSERT_TRUE(im.ok()) << im.status();
  EXPECT_EQ(im->at(0, 1), 10);
  EXPECT_EQ(im->at(1, 1), 11);
  EXPECT_EQ(im->at(0, 0), 20);
  EXPECT_EQ(im->at(1, 0), 21);
  EXPECT_EQ(EncodePfm(*im), "Pf\n2 2\n-1\n" + bytes.substr(12))
      << "writer emits scale -1 and the same row order";
  EXPECT_EQ(DecodePfm(bytes.substr(0, bytes.size() - 1)).status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(DecodePfm("PF\n2 2\n-1\n").status().code(), StatusCode::kUnimplemented);
}

TEST(ImageTest, SizeLimitsAreChecked) {
  EXPECT_FALSE(Image::Create(0, 5, 3).ok());
  EXPECT_FALSE(Image::Create(5, 5, 2).ok());
  EXPECT_FALSE(Image::Create(kMaxImageDimension + 1, 1, 1).ok());
  EXPECT_TRUE(Image::Create(16, 16, 1).ok());
}

}  // namespace
}  // namespace noctua
