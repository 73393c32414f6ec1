// The learned colourspace baselines of Clement et al. 2020 (docs/models.md, Colourspace
// baselines): SumLog, SumLog-E and MLP-E. Each maps both RGB images of a pair to one grey
// channel in [-1, 1]; the result enters FeatNet as three equal channels in [0, 1]
// (GreyToFeatNetInput).
//
//   SumLog    g = sum_c a_c log(clamp(I_c, 1e-3, 1)), a = a~ / ||a~||_1, a~ a learned
//             3-vector, initialised U(-0.2, 0.2) from torch's global generator
//   SumLog-E  the same with a~ predicted per pair by the Siamese encoder below
//   MLP-E     per-pixel MLP (1 x 1 convolutions) 6 -> 16 -> 16 -> 16 -> 16 -> 16 -> 1, PReLU
//             after all but the last, on [R, G, B, e1, e2, e3] with e the encoder's 3 outputs
//             broadcast over the image
//   then each: instance norm (no affine), / 3, clamp to [-1, 1] (PostProcessGrey).
//
// Encoder (both images through one shared branch, resized to encoder_width x encoder_height
// first: the public code ran it on 256 x 192 copies, which also keeps batch norm well defined
// for tiny inputs): branch = Stage(3 -> 32, k5), Stage(32 -> 64, k3), Stage(64 -> 128, k3);
// the two branch outputs are concatenated (256 channels), then Stage(256 -> 256, k3) x 3,
// global average pooling and a linear layer to 3 values. Stage = conv (stride 2, padding k/2),
// BN, PReLU, residual block; residual block = PReLU(x + BN(conv3(PReLU(BN(conv3(x)))))).
// Thread-safety: as any torch module.
#ifndef NOCTUA_CORE_MODELS_COLOURSPACE_H_
#define NOCTUA_CORE_MODELS_COLOURSPACE_H_

#include <vector>

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/activation.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/pimpl.h>

#include "core/models/method_registry.h"
#include "core/util/status.h"

namespace noctua {

// Instance norm without affine parameters over H x W, / 3, clamp to [-1, 1]. (B, 1, H, W).
at::Tensor PostProcessGrey(const at::Tensor& grey);
// (B, 1, H, W) in [-1, 1] -> (B, 3, H, W) in [0, 1]: (g + 1) / 2 repeated.
at::Tensor GreyToFeatNetInput(const at::Tensor& grey);
// sum_c a_c log(clamp(I_c, 1e-3, 1)): rgb (B, 3, H, W), a (B, 3) or (3,) -> (B, 1, H, W).
at::Tensor SumLogImage(const at::Tensor& rgb, const at::Tensor& a);

class ResidualBlockImpl : public torch::nn::Module {
 public:
  explicit ResidualBlockImpl(int64_t channels);
  at::Tensor forward(const at::Tensor& x);

 private:
  torch::nn::Conv2d conv1_{nullptr}, conv2_{nullptr};
  torch::nn::BatchNorm2d bn1_{nullptr}, bn2_{nullptr};
  torch::nn::PReLU act1_{nullptr}, act2_{nullptr};
};
TORCH_MODULE(ResidualBlock);

class EncoderStageImpl : public torch::nn::Module {
 public:
  EncoderStageImpl(int64_t in, int64_t out, int64_t kernel);
  at::Tensor forward(const at::Tensor& x);

 private:
  torch::nn::Conv2d conv_{nullptr};
  torch::nn::BatchNorm2d bn_{nullptr};
  torch::nn::PReLU act_{nullptr};
  ResidualBlock res_{nullptr};
};
TORCH_MODULE(EncoderStage);

// The Siamese pair encoder: (source, target) RGB in [0, 1] -> (B, 3).
class PairEncoderImpl : public torch::nn::Module {
 public:
  // 0 for either size: no resizing (then each side must stay >= 64 pixels for the six
  // stride-2 stages to keep batch norm statistics over more than one value per channel).
  PairEncoderImpl(int64_t encoder_width = 256, int64_t encoder_height = 192);
  at::Tensor forward(const at::Tensor& source, const at::Tensor& target);

 private:
  int64_t width_, height_;
  std::vector<EncoderStage> branch_, trunk_;
  torch::nn::Linear fc_{nullptr};
};
TORCH_MODULE(PairEncoder);

struct GreyPair {
  at::Tensor source, target;  // (B, 1, H, W) in [-1, 1]
  at::Tensor coefficients;    // SumLog(-E): a (3,) or (B, 3); MLP-E: the encoder output (B, 3)
};

// One of SumLog, SumLog-E, MLP-E (ImageTransform::kSumLog, kSumLogE, kMlpE).
class ColourspaceImpl : public torch::nn::Module {
 public:
  explicit ColourspaceImpl(ImageTransform kind, int64_t encoder_width = 256,
                           int64_t encoder_height = 192);

  // source, target: (B, 3, H, W) RGB in [0, 1], same size.
  GreyPair forward(const at::Tensor& source, const at::Tensor& target);

  ImageTransform kind() const { return kind_; }

 private:
  at::Tensor Mlp(const at::Tensor& rgb, const at::Tensor& e);

  ImageTransform kind_;
  at::Tensor a_tilde_;  // kSumLog
  PairEncoder encoder_{nullptr};
  std::vector<torch::nn::Conv2d> mlp_;
  std::vector<torch::nn::PReLU> mlp_act_;
};
TORCH_MODULE(Colourspace);

// INVALID_ARGUMENT unless kind is one of the colourspace transforms.
StatusOr<Colourspace> MakeColourspace(ImageTransform kind);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_COLOURSPACE_H_
