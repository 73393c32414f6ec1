#include "core/models/perceptual_loss.h"

#include <optional>

#include <c10/core/GradMode.h>
#include <ATen/ATen.h>
#include <fmt/format.h>

#include "core/models/autocast.h"
#include "core/models/tensor_checks.h"

namespace noctua {

LossNetworkImpl::LossNetworkImpl() {
  vgg_ = register_module("features", Vgg16Features(4));
  mean_ = register_buffer("mean", at::tensor({0.485, 0.456, 0.406}, at::kFloat).view({1, 3, 1, 1}));
  std_ = register_buffer("std", at::tensor({0.229, 0.224, 0.225}, at::kFloat).view({1, 3, 1, 1}));
  for (at::Tensor& p : parameters()) p.set_requires_grad(false);
  eval();
}

Vgg16Taps LossNetworkImpl::forward(const at::Tensor& x) {
  return vgg_->forward((x - mean_.to(x.scalar_type())) / std_.to(x.scalar_type()));
}

StatusOr<LossNetwork> MakeLossNetwork(const ResolvedVgg16Weights& weights) {
  LossNetwork net;
  if (weights.info.from_file) {
    NOCTUA_RETURN_IF_ERROR(CopyVgg16Weights(weights.tensors, &net->vgg()));
  } else {
    InitVgg16Random(&net->vgg(), static_cast<uint64_t>(weights.info.fallback_seed));
  }
  return net;
}

at::Tensor GramMatrix(const at::Tensor& f) {
  at::Tensor flat = f.reshape({f.size(0), f.size(1), f.size(2) * f.size(3)});
  return at::bmm(flat, flat.transpose(1, 2));
}

StatusOr<at::Tensor> ContentLoss(const Vgg16Taps& transformed, const Vgg16Taps& content) {
  if (!transformed.relu3_3.defined() || !content.relu3_3.defined() ||
      !transformed.relu3_3.sizes().equals(content.relu3_3.sizes())) {
    return InvalidArgumentError(fmt::format("content loss: relu3_3 taps {} and {} must match",
                                            ShapeString(transformed.relu3_3),
                                            ShapeString(content.relu3_3)));
  }
  return CatchTorchErrors("content loss", [&]() -> StatusOr<at::Tensor> {
    return (transformed.relu3_3 - content.relu3_3).pow(2).mean();
  });
}

StatusOr<at::Tensor> StyleLoss(const Vgg16Taps& transformed, const Vgg16Taps& style, int power) {
  if (power != 1 && power != 2) {
    return InvalidArgumentError(fmt::format("style loss: power must be 1 or 2 (got {})", power));
  }
  const at::Tensor* outs[] = {&transformed.relu1_2, &transformed.relu2_2, &transformed.relu3_3,
                              &transformed.relu4_3};
  const at::Tensor* refs[] = {&style.relu1_2, &style.relu2_2, &style.relu3_3, &style.relu4_3};
  for (int j = 0; j < 4; ++j) {
    const at::Tensor& a = *outs[j];
    const at::Tensor& b = *refs[j];
    if (!a.defined() || !b.defined() || a.dim() != 4 || b.dim() != 4 || a.size(1) != b.size(1) ||
        (b.size(0) != 1 && b.size(0) != a.size(0))) {
      return InvalidArgumentError(fmt::format("style loss: tap {} shapes {} and {} do not match",
                                              j, ShapeString(a), ShapeString(b)));
    }
  }
  return CatchTorchErrors("style loss", [&]() -> StatusOr<at::Tensor> {
    at::Tensor total;
    for (int j = 0; j < 4; ++j) {
      const at::Tensor& a = *outs[j];
      const at::Tensor& b = *refs[j];
      const double hwc_a = static_cast<double>(a.size(1) * a.size(2) * a.size(3));
      const double hwc_b = static_cast<double>(b.size(1) * b.size(2) * b.size(3));
      // Each Gram matrix is normalised by its own H W C, so the style image may differ in size.
      at::Tensor d = GramMatrix(a) / hwc_a - GramMatrix(b) / hwc_b;  // (B, C, C)
      at::Tensor sq = d.pow(2).sum({1, 2});                           // (B,)
      // clamp_min keeps the gradient of the norm finite (zero) where the difference vanishes.
      at::Tensor per = power == 2 ? sq : sq.clamp_min(1e-30).sqrt();
      total = total.defined() ? total + per : per;
    }
    return total.mean();
  });
}

StatusOr<PerceptualLosses> ComputePerceptualLosses(LossNetworkImpl& net,
                                                   const at::Tensor& transformed,
                                                   const at::Tensor& target,
                                                   const at::Tensor& source, int style_power) {
  NOCTUA_RETURN_IF_ERROR(CheckImageBatch(transformed, "transformed", 3, 8));
  NOCTUA_RETURN_IF_ERROR(CheckImageBatch(target, "target", 3, 8));
  NOCTUA_RETURN_IF_ERROR(CheckImageBatch(source, "source", 3, 8));
  if (!transformed.sizes().equals(target.sizes())) {
    return InvalidArgumentError("perceptual losses: transformed and target sizes differ");
  }
  return CatchTorchErrors("perceptual losses", [&]() -> StatusOr<PerceptualLosses> {
    Vgg16Taps out = net.forward(transformed);
    Vgg16Taps content, style;
    {
      c10::NoGradGuard no_grad;
      content = net.forward(target);
      style = net.forward(source);
    }
    // Under bf16 autocast the loss network's convolutions ran in bf16; Gram matrices and
    // differences of near-equal features need float32.
    std::optional<AutocastScope> float32;
    if (AutocastEnabled()) {
      float32.emplace(false);
      auto f = [](const at::Tensor& t) { return t.defined() ? t.to(at::kFloat) : t; };
      for (Vgg16Taps* t : {&out, &content, &style}) {
        *t = Vgg16Taps{f(t->relu1_2), f(t->relu2_2), f(t->relu3_3), f(t->relu4_3), f(t->relu5_3)};
      }
    }
    PerceptualLosses losses;
    NOCTUA_ASSIGN_OR_RETURN(losses.content, ContentLoss(out, content));
    NOCTUA_ASSIGN_OR_RETURN(losses.style, StyleLoss(out, style, style_power));
    return losses;
  });
}

}  // namespace noctua
