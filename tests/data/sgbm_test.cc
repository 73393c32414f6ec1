#include "core/data/sgbm.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "core/util/cancellation.h"

namespace noctua {
namespace {

constexpr int kWidth = 320, kHeight = 400;
constexpr int64_t kOneCall = std::numeric_limits<int64_t>::max();

// A slanted plane: the true disparity grows from 6 px at the top row to 21 at the bottom.
int TrueDisparity(int y) { return 6 + 15 * y / (kHeight - 1); }

// A random-dot pair (blurred noise, so SGBM has texture at every scale it looks at) whose
// right image is the left one shifted by TrueDisparity(y) in each row.
struct Pair {
  std::vector<uint8_t> left, right;
};
Pair MakePair() {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> noise(0, 255);
  // Room for the 24-column offset and the largest shift, 21 px, right of the last column.
  const int wide = kWidth + 48;
  std::vector<float> raw(static_cast<size_t>(wide) * kHeight);
  for (float& v : raw) v = static_cast<float>(noise(rng));
  std::vector<float> smooth(raw.size());
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < wide; ++x) {
      const int xl = std::max(0, x - 1), xr = std::min(wide - 1, x + 1);
      smooth[y * wide + x] = (raw[y * wide + xl] + 2 * raw[y * wide + x] + raw[y * wide + xr]) / 4;
    }
  }
  Pair p;
  p.left.resize(static_cast<size_t>(kWidth) * kHeight);
  p.right.resize(p.left.size());
  for (int y = 0; y < kHeight; ++y) {
    for (int x = 0; x < kWidth; ++x) {
      // right(x) = left(x - d): a point at left column x is at column x - d on the right.
      p.left[y * kWidth + x] = static_cast<uint8_t>(smooth[y * wide + x + 24]);
      p.right[y * kWidth + x] = static_cast<uint8_t>(smooth[y * wide + x + 24 + TrueDisparity(y)]);
    }
  }
  return p;
}

// Pixels (right of the search range) whose disparity is within 1 px of the truth.
int CorrectPixels(const std::vector<int16_t>& fixed, const SgbmParameters& sp) {
  int good = 0;
  for (int y = 0; y < kHeight; ++y) {
    for (int x = sp.num_disparities; x < kWidth; ++x) {
      const int16_t v = fixed[y * kWidth + x];
      good += v >= 0 && std::fabs(v / 16.0 - TrueDisparity(y)) <= 1.0;
    }
  }
  return good;
}

TEST(SgbmTest, StripsGiveWhatOneCallGives) {
  const Pair p = MakePair();
  const SgbmParameters sp;
  std::vector<int16_t> one(p.left.size()), strips(p.left.size());
  ASSERT_TRUE(RunSgbm(p.left.data(), p.right.data(), kWidth, kHeight, sp, one.data(), kOneCall)
                  .ok());
  // Strips of 48 rows: nine of them, each a fraction of its context.
  ASSERT_TRUE(RunSgbm(p.left.data(), p.right.data(), kWidth, kHeight, sp, strips.data(),
                      int64_t{kWidth} * 48)
                  .ok());
  // Against the truth the pair was made from: one call finds the slant almost everywhere...
  const int searched = kHeight * (kWidth - sp.num_disparities);
  const int good_one = CorrectPixels(one, sp), good_strips = CorrectPixels(strips, sp);
  EXPECT_GT(good_one, 0.9 * searched);
  // ...and the strips find it as well, pixel for pixel nearly the same map.
  EXPECT_GE(good_strips, good_one - searched / 200);
  int same = 0;
  for (size_t i = 0; i < one.size(); ++i) same += one[i] == strips[i];
  EXPECT_GT(same, 0.99 * one.size());
}

TEST(SgbmTest, ACancelledRequestStopsBetweenStrips) {
  const Pair p = MakePair();
  std::vector<int16_t> out(p.left.size());
  int checks = 0;
  const Cancellation cancelled(Cancellation::Clock::time_point::max(),
                               [&checks] { return ++checks > 0; }, "the client cancelled");
  {
    CancellationScope scope(&cancelled);
    const Status s = RunSgbm(p.left.data(), p.right.data(), kWidth, kHeight, SgbmParameters{},
                             out.data(), int64_t{kWidth} * 48);
    EXPECT_EQ(s.code(), StatusCode::kCancelled) << s;
    EXPECT_NE(s.message().find("disparity"), std::string::npos) << s;
    EXPECT_EQ(checks, 1);  // the first strip ran, the second was never started
    // A pair within one strip is one OpenCV call, which nothing interrupts: it completes.
    checks = 0;
    EXPECT_TRUE(RunSgbm(p.left.data(), p.right.data(), kWidth, kHeight, SgbmParameters{},
                        out.data(), kOneCall)
                    .ok());
    EXPECT_EQ(checks, 0);
  }
  const Cancellation expired(Cancellation::Clock::now(), nullptr, "");
  CancellationScope scope(&expired);
  const Status late = RunSgbm(p.left.data(), p.right.data(), kWidth, kHeight, SgbmParameters{},
                              out.data(), int64_t{kWidth} * 48);
  EXPECT_EQ(late.code(), StatusCode::kDeadlineExceeded) << late;
}

TEST(SgbmTest, RefusesAnEmptyImage) {
  std::vector<int16_t> out(1);
  const uint8_t pixel = 0;
  EXPECT_EQ(RunSgbm(&pixel, &pixel, 0, 1, SgbmParameters{}, out.data()).code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace noctua
