#include "core/data/image_header.h"

#include <string>
#include <string_view>
#include <tuple>

#include <gtest/gtest.h>

#include "core/data/image_codec.h"

namespace noctua {
namespace {

Image Gradient(int width, int height, int channels) {
  Image image(width, height, channels);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      for (int c = 0; c < channels; ++c) image.at(x, y, c) = static_cast<uint8_t>(x + 3 * y + c);
    }
  }
  return image;
}

// The header's size against the encoder's input (libpng and libjpeg write the headers).
TEST(ImageHeaderTest, ReadsTheSizeOfEncodedPngAndJpeg) {
  for (const auto& [w, h, c] : {std::tuple{37, 5, 1}, std::tuple{640, 480, 3},
                                std::tuple{1, 1000, 3}}) {
    const Image image = Gradient(w, h, c);
    for (const bool png : {true, false}) {
      SCOPED_TRACE(::testing::Message() << w << " x " << h << (png ? " png" : " jpeg"));
      StatusOr<std::string> bytes = png ? EncodePng(image) : EncodeJpeg(image);
      ASSERT_TRUE(bytes.ok()) << bytes.status();
      StatusOr<ImageHeaderSize> size = PeekImageSize(*bytes);
      ASSERT_TRUE(size.ok()) << size.status();
      EXPECT_EQ(size->width, w);
      EXPECT_EQ(size->height, h);
      // Cut inside the header: an error, never a size.
      StatusOr<ImageHeaderSize> cut = PeekImageSize(std::string_view(*bytes).substr(0, 20));
      EXPECT_FALSE(cut.ok());
      EXPECT_EQ(cut.status().code(), StatusCode::kInvalidArgument);
    }
  }
}

TEST(ImageHeaderTest, RefusesWhatIsNotAnEncodedImage) {
  for (const std::string& bytes : {std::string(), std::string("Pf\n4 4\n-1\n"),
                                  std::string("GIF89a......"), std::string("\xFF\xD8\xFF\xD9")}) {
    StatusOr<ImageHeaderSize> size = PeekImageSize(bytes);
    ASSERT_FALSE(size.ok()) << bytes;
    EXPECT_EQ(size.status().code(), StatusCode::kInvalidArgument);
  }
  EXPECT_EQ(PeekImageSize("\xFF\xD8\xFF\xD9").status().message(),
            "corrupt JPEG: no frame header (truncated or not an image)");
}

}  // namespace
}  // namespace noctua
