#include "core/models/deform_conv.h"

#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "core/models/tensor_file.h"

namespace noctua {
namespace {

double MaxAbsDiff(const at::Tensor& a, const at::Tensor& b) {
  return (a.to(at::kDouble) - b.to(at::kDouble)).abs().max().item<double>();
}

// The reference of tests/models/deform_conv_reference.py (torchvision's deform_conv2d).
const NamedTensors* Reference() {
  static const NamedTensors* ref = []() -> const NamedTensors* {
    const std::string out = ::testing::TempDir() + "/deform_conv_reference.ntf";
    const std::string cmd = std::string("/usr/bin/python3 ") + NOCTUA_SOURCE_DIR +
                            "/tests/models/deform_conv_reference.py --out " + out;
    if (std::system(cmd.c_str()) != 0) return nullptr;
    StatusOr<NamedTensors> r = ReadTensorFile(out);
    return r.ok() ? new NamedTensors(std::move(*r)) : nullptr;
  }();
  return ref;
}

at::Tensor Get(const NamedTensors& r, const std::string& name) {
  const at::Tensor* t = FindTensor(r, name);
  return t != nullptr ? *t : at::Tensor();
}

// How many kernel samples of `offset` fall wholly outside the input (all four bilinear corners
// outside) and how many straddle its border (some corners in, some out).
std::pair<int64_t, int64_t> OutsideAndAcross(const at::Tensor& input, const at::Tensor& offset,
                                             int64_t kh, int64_t kw, int64_t padding) {
  const int64_t H = input.size(2), W = input.size(3);
  const auto o = offset.accessor<double, 4>();
  int64_t outside = 0, across = 0;
  for (int64_t b = 0; b < offset.size(0); ++b) {
    for (int64_t k = 0; k < kh * kw; ++k) {
      for (int64_t y = 0; y < offset.size(2); ++y) {
        for (int64_t x = 0; x < offset.size(3); ++x) {
          const double sy = static_cast<double>(y - padding + k / kw) + o[b][2 * k][y][x];
          const double sx = static_cast<double>(x - padding + k % kw) + o[b][2 * k + 1][y][x];
          const bool in_y = sy > -1 && sy < static_cast<double>(H);
          const bool in_x = sx > -1 && sx < static_cast<double>(W);
          if (!in_y || !in_x) {
            ++outside;
          } else if (sy < 0 || sy > static_cast<double>(H - 1) || sx < 0 ||
                     sx > static_cast<double>(W - 1)) {
            ++across;
          }
        }
      }
    }
  }
  return {outside, across};
}

// torchvision.ops.deform_conv2d on seeded inputs, in float64 and in float32 (as the network
// runs it). Measured on this machine (2026-12-24): float64 within 5.3e-15, float32 within
// 3.7e-6 of outputs up to 13 in magnitude (a float's rounding of 13 is 1e-6).
TEST(DeformConv2dTest, MatchesTorchvisionWithSamplesInsideAcrossAndOutsideTheImage) {
  const NamedTensors* ref = Reference();
  ASSERT_NE(ref, nullptr) << "deform_conv_reference.py failed (needs Debian's "
                             "python3-torchvision)";
  for (const std::string name : {"a", "b"}) {
    SCOPED_TRACE(name);
    const at::Tensor input = Get(*ref, name + ".input");
    const at::Tensor offset = Get(*ref, name + ".offset");
    const at::Tensor weight = Get(*ref, name + ".weight");
    const at::Tensor output = Get(*ref, name + ".output");
    const at::Tensor bias = Get(*ref, name + ".bias");  // undefined for "b"
    ASSERT_TRUE(input.defined() && offset.defined() && weight.defined() && output.defined());
    const int64_t padding = Get(*ref, name + ".padding")[0].item<int64_t>();
    const auto [outside, across] =
        OutsideAndAcross(input, offset, weight.size(2), weight.size(3), padding);
    EXPECT_GT(outside, 20);
    EXPECT_GT(across, 20);

    const at::Tensor mine = DeformConv2d(input, offset, weight, bias, padding);
    ASSERT_TRUE(mine.sizes().equals(output.sizes()));
    const double diff64 = MaxAbsDiff(mine, output);
    const auto f = [](const at::Tensor& t) { return t.defined() ? t.to(at::kFloat) : t; };
    const double diff32 =
        MaxAbsDiff(DeformConv2d(f(input), f(offset), f(weight), f(bias), padding), output);
    const double scale = output.abs().max().item<double>();
    std::printf("%s: %lld samples outside, %lld across the border; max |difference| float64 "
                "%.3g, float32 %.3g (max |value| %.3g)\n",
                name.c_str(), static_cast<long long>(outside), static_cast<long long>(across),
                diff64, diff32, scale);
    EXPECT_LT(diff64, 1e-13);
    EXPECT_LT(diff32, 1e-6 * (1 + scale));
  }
}

// Without the reference: zero offsets are the regular convolution, and one whole-pixel offset
// (dy, dx) for every tap is the convolution of the input shifted by it, zeros shifted in.
TEST(DeformConv2dTest, WholePixelOffsetsAreAShiftedRegularConvolution) {
  at::manual_seed(5);
  const at::Tensor input = at::rand({2, 3, 10, 12}, at::kDouble);
  const at::Tensor weight = at::randn({4, 3, 3, 3}, at::kDouble);
  const at::Tensor bias = at::randn({4}, at::kDouble);
  const at::Tensor zero = at::zeros({2, 18, 10, 12}, at::kDouble);
  EXPECT_LT(MaxAbsDiff(DeformConv2d(input, zero, weight, bias, 1),
                       at::conv2d(input, weight, bias, {1, 1}, {1, 1})),
            1e-12);

  // Without padding every tap's own position is inside the input, so the shift alone decides
  // what lies outside.
  const int64_t dy = 2, dx = -1;
  at::Tensor offset = at::zeros({2, 9, 2, 8, 10}, at::kDouble);
  offset.select(2, 0).fill_(static_cast<double>(dy));
  offset.select(2, 1).fill_(static_cast<double>(dx));
  // shifted(y, x) = input(y + dy, x + dx), zero where that lies outside.
  at::Tensor shifted = at::zeros_like(input);
  shifted.narrow(2, 0, 10 - dy).narrow(3, -dx, 12 + dx) =
      input.narrow(2, dy, 10 - dy).narrow(3, 0, 12 + dx);
  EXPECT_LT(MaxAbsDiff(DeformConv2d(input, offset.view({2, 18, 8, 10}), weight, bias, 0),
                       at::conv2d(shifted, weight, bias)),
            1e-12);
}

TEST(DeformConv2dTest, MisshapenArgumentsThrow) {
  const at::Tensor input = at::rand({1, 3, 8, 8});
  const at::Tensor weight = at::rand({4, 3, 3, 3});
  EXPECT_NO_THROW(DeformConv2d(input, at::zeros({1, 18, 8, 8}), weight, {}, 1));
  EXPECT_THROW(DeformConv2d(input, at::zeros({1, 9, 8, 8}), weight, {}, 1), c10::Error);
  EXPECT_THROW(DeformConv2d(input, at::zeros({1, 18, 6, 6}), weight, {}, 1), c10::Error);
  EXPECT_THROW(DeformConv2d(input, at::zeros({1, 18, 8, 8}), at::rand({4, 2, 3, 3}), {}, 1),
               c10::Error);
  EXPECT_THROW(DeformConv2d(input, at::zeros({1, 18, 8, 8}), weight, at::rand({3}), 1),
               c10::Error);
}

}  // namespace
}  // namespace noctua
