// FeatNet (docs/models.md, FeatNet): a U-Net with a VGG16 encoder (no batch norm) and two
// normalised decoders (instance norm by default, the paper's batch norm as an option), one
// for keypoint detector logits and one for scores, plus dense 960-d descriptors from the
// encoder.
//
//   encoder  e1 relu1_2 (64, 1/1), e2 relu2_2 (128, 1/2), e3 relu3_3 (256, 1/4),
//            e4 relu4_3 (512, 1/8), e5 relu5_3 (512, 1/16): Vgg16Features, registered as
//            "encoder.features.<torchvision index>"
//   decoder  Up(e5 + e4 -> 512, 3 convs), Up(+ e3 -> 256, 3), Up(+ e2 -> 128, 2),
//            Up(+ e1 -> 64, 2), 1x1 conv 64 -> 1. Up = bilinear x2 (align_corners false) to
//            the skip's size, concatenate [skip, upsampled], then (conv3x3, norm, ReLU) x n
//            with norm an affine instance norm ("in<i>", default) or batch norm ("bn<i>",
//            the paper's; DecoderNorm in model_options.h says why)
//   scores   sigmoid of the score decoder (default) or a softmax over the whole image divided
//            by its maximum (ScoreActivation::kImageSoftmax); both in [0, 1]
//   descriptors  e1..e4 resized bilinearly (align_corners false) to H x W and concatenated:
//            64 + 128 + 256 + 512 = 960 channels; e5 feeds only the decoders. With
//            DescriptorNorm::kImage (default) each channel is then standardised over the
//            image's pixels (model_options.h says why)
//   keypoints    one per 16 x 16 cell, spatial softmax of the detector logits in the cell
//            (CellSoftmaxKeypoints); descriptors and scores sampled there bilinearly, each
//            descriptor normalised over its 960 channels (NormaliseDescriptors)
// Input: RGB in [0, 1] as is (no ImageNet normalisation, as the public code), H and W
// multiples of 16.
// Thread-safety: as any torch module.
#ifndef NOCTUA_CORE_MODELS_FEATNET_H_
#define NOCTUA_CORE_MODELS_FEATNET_H_

#include <vector>

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/functional/instancenorm.h>  // needed first by the module header (1.13)
#include <torch/nn/modules/instancenorm.h>
#include <torch/nn/pimpl.h>

#include "core/models/model_options.h"
#include "core/models/vgg16.h"
#include "core/util/status.h"

namespace noctua {

inline constexpr int64_t kDescriptorChannels = 960;

struct FeatNetOutput {
  at::Tensor detector;     // (B, 1, H, W) detector logits (before the cell softmax)
  at::Tensor scores;       // (B, 1, H, W) in [0, 1]
  at::Tensor descriptors;  // (B, 960, H, W) dense, unnormalised
  at::Tensor keypoints;              // (B, N, 2) (u, v), N = H W / 256
  at::Tensor keypoint_descriptors;   // (B, N, 960) normalised
  at::Tensor keypoint_scores;        // (B, N) in [0, 1]
};

// Bilinear x2 upsampling to the skip's size, concatenation, then n x (conv3x3, norm, ReLU).
class UpBlockImpl : public torch::nn::Module {
 public:
  UpBlockImpl(int64_t in_channels, int64_t out_channels, int num_convs, DecoderNorm norm);
  at::Tensor forward(const at::Tensor& below, const at::Tensor& skip);

 private:
  std::vector<torch::nn::Conv2d> convs_;
  std::vector<torch::nn::BatchNorm2d> batch_norms_;        // DecoderNorm::kBatch
  std::vector<torch::nn::InstanceNorm2d> instance_norms_;  // DecoderNorm::kInstance
};
TORCH_MODULE(UpBlock);

// The four Up blocks and the 1 x 1 output convolution.
class FeatNetDecoderImpl : public torch::nn::Module {
 public:
  explicit FeatNetDecoderImpl(DecoderNorm norm);
  // Returns (B, 1, H, W) logits.
  at::Tensor forward(const Vgg16Taps& e);

 private:
  UpBlock up1_{nullptr}, up2_{nullptr}, up3_{nullptr}, up4_{nullptr};
  torch::nn::Conv2d out_{nullptr};
};
TORCH_MODULE(FeatNetDecoder);

class FeatNetImpl : public torch::nn::Module {
 public:
  explicit FeatNetImpl(const FeatNetOptions& options = {});

  // x: (B, 3, H, W) in [0, 1], H and W multiples of 16 (CheckImageBatch(x, "image", 3, 16)).
  FeatNetOutput forward(const at::Tensor& x);

  Vgg16FeaturesImpl& encoder() { return *encoder_; }
  const FeatNetOptions& options() const { return options_; }

  // Activation recomputation while training (core/models/recompute.h, models.recompute):
  // the decoders' activations, and the encoder's within its blocks, are recomputed in
  // backward instead of kept. Same values and gradients; less memory, more time.
  void set_recompute(bool decoders, bool encoder);

 private:
  at::Tensor RunDecoder(FeatNetDecoder decoder, const Vgg16Taps& e);

  FeatNetOptions options_;
  bool recompute_decoders_ = false;
  Vgg16Features encoder_{nullptr};
  FeatNetDecoder detector_{nullptr}, score_decoder_{nullptr};
};
TORCH_MODULE(FeatNet);

// (B, 960, H, W) dense descriptors from the encoder taps e1..e4 (bilinear resize, concat,
// then the per-image channel standardisation of kImage).
at::Tensor DenseDescriptors(const Vgg16Taps& e, int64_t height, int64_t width,
                            DescriptorNorm norm);

// A FeatNet whose encoder holds the given VGG16 weights (ImageNet from the file), or
// InitVgg16Standard(seed) for the fallback. Decoders keep torch's default initialisation.
StatusOr<FeatNet> MakeFeatNet(const ResolvedVgg16Weights& weights, const FeatNetOptions& options,
                              uint64_t seed);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_FEATNET_H_
