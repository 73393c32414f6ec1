// Deformable convolution (J. Dai et al., "Deformable Convolutional Networks", ICCV 2017) as
// torchvision.ops.deform_conv2d computes it with stride 1, dilation 1, one offset group and no
// mask: the convolution of ALIKED's blocks 3 and 4 (core/models/aliked.h). libtorch has no
// such op, so it is written from ATen's: the K = kh * kw sampling positions of every output
// pixel become one grid_sampler call (bilinear, zero outside the image), whose output is the
// im2col matrix of a regular convolution, multiplied by the weight in one matmul.
//
//   output pixel (y, x), kernel tap k = (i, j) in row-major order over the kh x kw window:
//     samples input(y - padding + i + dy_k, x - padding + j + dx_k), bilinearly; a corner
//     outside the image counts zero
//   dy_k, dx_k: offset channels 2k and 2k + 1 at (y, x)
//
// Thread-safety: pure function.
#ifndef NOCTUA_CORE_MODELS_DEFORM_CONV_H_
#define NOCTUA_CORE_MODELS_DEFORM_CONV_H_

#include <cstdint>

#include <ATen/core/Tensor.h>

namespace noctua {

// input:  B x C x H x W float
// offset: B x 2 kh kw x Ho x Wo, Ho = H + 2 padding - kh + 1 (Wo likewise)
// weight: O x C x kh x kw
// bias:   O, or undefined for none
// Returns B x O x Ho x Wo. Misshapen arguments throw c10::Error (TORCH_CHECK), as ATen's own
// convolutions do; callers at a module boundary catch it (CatchTorchErrors).
at::Tensor DeformConv2d(const at::Tensor& input, const at::Tensor& offset,
                        const at::Tensor& weight, const at::Tensor& bias, int64_t padding);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_DEFORM_CONV_H_
