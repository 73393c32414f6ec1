// The fixed VGG16 loss network and the perceptual losses of TransNet (docs/models.md, VGG16;
// paper eqs. content_loss, gram_matrix, style_loss).
//
//   phi_j(x)       VGG16 features at tap j of the ImageNet-normalised input x in [0, 1]
//   content        (1 / (H C W)) ||phi_relu3_3(y_hat) - phi_relu3_3(y_t)||^2, mean over batch
//   G_j(x)         phi'_j(x)^T phi'_j(x)   (C_j x C_j; phi' is the H_j W_j x C_j reshape)
//   style          sum_{j in relu1_2, relu2_2, relu3_3, relu4_3}
//                    ||(G_j(y_hat) - G_j(y_s)) / (H_j W_j C_j)||_F ^ power, mean over batch
// power = 1 is the paper's equation as written (default), 2 is Johnson et al.'s squared form
// (docs/models.md gives the magnitudes that go with the paper's weights 1e-5).
// Thread-safety: as any torch module; the loss functions are pure.
#ifndef NOCTUA_CORE_MODELS_PERCEPTUAL_LOSS_H_
#define NOCTUA_CORE_MODELS_PERCEPTUAL_LOSS_H_

#include <ATen/core/Tensor.h>
#include <torch/nn/module.h>
#include <torch/nn/pimpl.h>

#include "core/models/vgg16.h"
#include "core/util/status.h"

namespace noctua {

// VGG16 blocks 1-4 with frozen parameters (requires_grad false), applying the ImageNet
// normalisation (x - [0.485, 0.456, 0.406]) / [0.229, 0.224, 0.225] itself. Gradients still
// flow to the input (TransNet's output).
class LossNetworkImpl : public torch::nn::Module {
 public:
  LossNetworkImpl();

  // x: (B, 3, H, W) RGB in [0, 1], H and W multiples of 8. Taps relu1_2 .. relu4_3.
  Vgg16Taps forward(const at::Tensor& x);

  Vgg16FeaturesImpl& vgg() { return *vgg_; }

 private:
  Vgg16Features vgg_{nullptr};
  at::Tensor mean_, std_;  // buffers (1, 3, 1, 1)
};
TORCH_MODULE(LossNetwork);

// A loss network with the given weights (ResolveVgg16Weights): copied from the file, or the
// random fallback from info.fallback_seed. Frozen, in eval mode.
StatusOr<LossNetwork> MakeLossNetwork(const ResolvedVgg16Weights& weights);

// Batched Gram matrices: f (B, C, H, W) -> (B, C, C) = F F^T with F the (C, H W) reshape;
// unnormalised, as the paper's eq. gram_matrix.
at::Tensor GramMatrix(const at::Tensor& f);

// Mean squared difference of the relu3_3 taps (paper eq. content_loss), a scalar.
StatusOr<at::Tensor> ContentLoss(const Vgg16Taps& transformed, const Vgg16Taps& content);

// Paper eq. style_loss with the Gram normalisation 1 / (H_j W_j C_j) and the norm raised to
// `power` (1 or 2), mean over the batch, a scalar. `style` may hold batch 1 (broadcast) or the
// same batch as `transformed`.
StatusOr<at::Tensor> StyleLoss(const Vgg16Taps& transformed, const Vgg16Taps& style,
                               int power = 1);

struct PerceptualLosses {
  at::Tensor style;    // scalar
  at::Tensor content;  // scalar
};
// Both losses for TransNet's output `transformed` of the `target` (night) image, with the
// `source` (day) image as the style image. Target and source features are computed without
// gradients. All three: (B, 3, H, W) in [0, 1].
StatusOr<PerceptualLosses> ComputePerceptualLosses(LossNetworkImpl& net,
                                                   const at::Tensor& transformed,
                                                   const at::Tensor& target,
                                                   const at::Tensor& source, int style_power = 1);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_PERCEPTUAL_LOSS_H_
