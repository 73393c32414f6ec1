// TransNet: the Johnson et al. image transformation network (docs/models.md, TransNet), which
// turns a night (target) image into a day-like one.
//
//   conv1  reflect-pad 4, conv 3->32 k9 s1, instance norm (affine), ReLU
//   conv2  reflect-pad 1, conv 32->64 k3 s2, IN, ReLU
//   conv3  reflect-pad 1, conv 64->128 k3 s2, IN, ReLU
//   res1..res5  x + IN(conv(ReLU(IN(conv(x)))))  (128 ch, k3, reflect-pad 1; no ReLU after +)
//   up1    nearest x2, reflect-pad 1, conv 128->64 k3, IN, ReLU
//   up2    nearest x2, reflect-pad 1, conv 64->32 k3, IN, ReLU
//   out    reflect-pad 4, conv 32->3 k9, then the output mode below
//
// Pixel range (docs/models.md): input and output are RGB in [0, 1], the range FeatNet and the
// loss network take. The last convolution has no activation; TransNetOutput::kSigmoid
// (default) squashes it with a sigmoid, kClamp clamps it to [0, 1].
// H and W must be multiples of 4 (both strided convolutions are undone by the upsamplings).
// Thread-safety: as any torch module.
#ifndef NOCTUA_CORE_MODELS_TRANSNET_H_
#define NOCTUA_CORE_MODELS_TRANSNET_H_

#include <vector>

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/pimpl.h>

#include "core/models/model_options.h"

namespace noctua {

// Affine instance normalisation over H x W per channel (eps 1e-5, no running statistics, the
// same in training and evaluation). Parameters "weight" (init 1) and "bias" (init 0).
class InstanceNormImpl : public torch::nn::Module {
 public:
  explicit InstanceNormImpl(int64_t channels);
  at::Tensor forward(const at::Tensor& x);
  at::Tensor weight, bias;
};
TORCH_MODULE(InstanceNorm);

// Reflection padding of k / 2, then a convolution.
class ReflectConvImpl : public torch::nn::Module {
 public:
  ReflectConvImpl(int64_t in, int64_t out, int64_t kernel, int64_t stride);
  at::Tensor forward(const at::Tensor& x);
  torch::nn::Conv2d conv{nullptr};

 private:
  int64_t pad_;
};
TORCH_MODULE(ReflectConv);

class TransNetImpl : public torch::nn::Module {
 public:
  explicit TransNetImpl(TransNetOutput output = TransNetOutput::kSigmoid);

  // x: (B, 3, H, W) in [0, 1], H and W multiples of 4 (CheckImageBatch(x, "image", 3, 4)).
  // Returns (B, 3, H, W) in [0, 1].
  at::Tensor forward(const at::Tensor& x);

  TransNetOutput output_mode() const { return output_; }

 private:
  TransNetOutput output_;
  ReflectConv conv1_{nullptr}, conv2_{nullptr}, conv3_{nullptr};
  InstanceNorm in1_{nullptr}, in2_{nullptr}, in3_{nullptr};
  std::vector<ReflectConv> res_conv_a_, res_conv_b_;
  std::vector<InstanceNorm> res_in_a_, res_in_b_;
  ReflectConv up1_{nullptr}, up2_{nullptr}, out_{nullptr};
  InstanceNorm up1_in_{nullptr}, up2_in_{nullptr};
};
TORCH_MODULE(TransNet);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_TRANSNET_H_
