#include "core/models/deform_conv.h"

#include <ATen/ATen.h>

namespace noctua {

at::Tensor DeformConv2d(const at::Tensor& input, const at::Tensor& offset,
                        const at::Tensor& weight, const at::Tensor& bias, int64_t padding) {
  TORCH_CHECK(input.dim() == 4, "DeformConv2d: input must be B x C x H x W");
  TORCH_CHECK(weight.dim() == 4 && weight.size(1) == input.size(1),
              "DeformConv2d: weight must be O x C x kh x kw with the input's C");
  TORCH_CHECK(padding >= 0, "DeformConv2d: negative padding");
  const int64_t B = input.size(0), C = input.size(1), H = input.size(2), W = input.size(3);
  const int64_t O = weight.size(0), kh = weight.size(2), kw = weight.size(3), K = kh * kw;
  const int64_t Ho = H + 2 * padding - kh + 1, Wo = W + 2 * padding - kw + 1;
  TORCH_CHECK(Ho > 0 && Wo > 0, "DeformConv2d: the kernel is larger than the padded input");
  TORCH_CHECK(offset.dim() == 4 && offset.size(0) == B && offset.size(1) == 2 * K &&
                  offset.size(2) == Ho && offset.size(3) == Wo,
              "DeformConv2d: offset must be B x 2 kh kw x Ho x Wo");
  TORCH_CHECK(!bias.defined() || (bias.dim() == 1 && bias.size(0) == O),
              "DeformConv2d: bias must have one value per output channel");

  // Where tap k = (i, j) of output pixel (y, x) samples, before its offset: (y - padding + i,
  // x - padding + j). Taps in row-major order, as the offset channels and the weight are.
  const auto options = offset.options();
  const at::Tensor tap_i = at::arange(kh, options).repeat_interleave(kw).view({1, K, 1, 1});
  const at::Tensor tap_j = at::arange(kw, options).repeat({kh}).view({1, K, 1, 1});
  const at::Tensor row = (at::arange(Ho, options) - padding).view({1, 1, Ho, 1});
  const at::Tensor col = (at::arange(Wo, options) - padding).view({1, 1, 1, Wo});
  const at::Tensor off = offset.view({B, K, 2, Ho, Wo});
  const at::Tensor y = off.select(2, 0) + (row + tap_i);  // B x K x Ho x Wo
  const at::Tensor x = off.select(2, 1) + (col + tap_j);
  // Pixels -> grid_sampler's coordinates with align_corners = false, (2 x + 1) / W - 1: defined
  // for a map one pixel wide too (ALIKED's last block is 1/32 of the image).
  const at::Tensor grid =
      at::stack({(2 * x + 1) / static_cast<double>(W) - 1,
                 (2 * y + 1) / static_cast<double>(H) - 1},
                -1)
          .view({B, K * Ho, Wo, 2});
  // B x C x (K Ho) x Wo, i.e. the B x (C K) x (Ho Wo) columns of an im2col.
  const at::Tensor columns = at::grid_sampler(input, grid, /*interpolation_mode=*/0,
                                              /*padding_mode=*/0, /*align_corners=*/false)
                                 .view({B, C * K, Ho * Wo});
  at::Tensor out = at::matmul(weight.reshape({O, C * K}), columns);  // B x O x (Ho Wo)
  if (bias.defined()) out = out + bias.view({1, O, 1});
  return out.view({B, O, Ho, Wo});
}

}  // namespace noctua
