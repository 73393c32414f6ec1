#include "core/models/colourspace.h"

#include <string>

#include <ATen/ATen.h>

namespace noctua {

at::Tensor PostProcessGrey(const at::Tensor& grey) {
  at::Tensor n = at::instance_norm(grey, /*weight=*/{}, /*bias=*/{}, /*running_mean=*/{},
                                   /*running_var=*/{}, /*use_input_stats=*/true, 0.1, 1e-5,
                                   /*cudnn_enabled=*/false);
  return at::clamp(n / 3.0, -1.0, 1.0);
}

at::Tensor GreyToFeatNetInput(const at::Tensor& grey) {
  return ((grey + 1.0) * 0.5).repeat({1, 3, 1, 1});
}

at::Tensor SumLogImage(const at::Tensor& rgb, const at::Tensor& a) {
  at::Tensor logs = at::log(at::clamp(rgb, 1e-3, 1.0));  // (B, 3, H, W)
  at::Tensor w = a.dim() == 1 ? a.view({1, 3, 1, 1}) : a.view({a.size(0), 3, 1, 1});
  return (logs * w).sum(1, /*keepdim=*/true);
}

ResidualBlockImpl::ResidualBlockImpl(int64_t c) {
  auto conv = [c] {
    return torch::nn::Conv2d(torch::nn::Conv2dOptions(c, c, 3).padding(1).bias(false));
  };
  conv1_ = register_module("conv1", conv());
  bn1_ = register_module("bn1", torch::nn::BatchNorm2d(c));
  act1_ = register_module("act1", torch::nn::PReLU());
  conv2_ = register_module("conv2", conv());
  bn2_ = register_module("bn2", torch::nn::BatchNorm2d(c));
  act2_ = register_module("act2", torch::nn::PReLU());
}

at::Tensor ResidualBlockImpl::forward(const at::Tensor& x) {
  at::Tensor h = act1_->forward(bn1_->forward(conv1_->forward(x)));
  return act2_->forward(x + bn2_->forward(conv2_->forward(h)));
}

EncoderStageImpl::EncoderStageImpl(int64_t in, int64_t out, int64_t kernel) {
  conv_ = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, kernel)
                                                        .stride(2)
                                                        .padding(kernel / 2)
                                                        .bias(false)));
  bn_ = register_module("bn", torch::nn::BatchNorm2d(out));
  act_ = register_module("act", torch::nn::PReLU());
  res_ = register_module("res", ResidualBlock(out));
}

at::Tensor EncoderStageImpl::forward(const at::Tensor& x) {
  return res_->forward(act_->forward(bn_->forward(conv_->forward(x))));
}

PairEncoderImpl::PairEncoderImpl(int64_t encoder_width, int64_t encoder_height)
    : width_(encoder_width), height_(encoder_height) {
  const int64_t branch[][3] = {{3, 32, 5}, {32, 64, 3}, {64, 128, 3}};
  for (int i = 0; i < 3; ++i) {
    branch_.push_back(register_module("branch" + std::to_string(i),
                                      EncoderStage(branch[i][0], branch[i][1], branch[i][2])));
  }
  for (int i = 0; i < 3; ++i) {
    trunk_.push_back(register_module("trunk" + std::to_string(i), EncoderStage(256, 256, 3)));
  }
  fc_ = register_module("fc", torch::nn::Linear(256, 3));
}

at::Tensor PairEncoderImpl::forward(const at::Tensor& source, const at::Tensor& target) {
  auto resize = [this](const at::Tensor& x) {
    if (width_ <= 0 || height_ <= 0 || (x.size(2) == height_ && x.size(3) == width_)) return x;
    return at::upsample_bilinear2d(x, {height_, width_}, /*align_corners=*/false);
  };
  // One pass over both images: the branch is shared (Siamese) and batch norm sees both.
  const int64_t B = source.size(0);
  at::Tensor h = at::cat({resize(source), resize(target)}, 0);
  for (EncoderStage& s : branch_) h = s->forward(h);
  h = at::cat({h.narrow(0, 0, B), h.narrow(0, B, B)}, 1);  // (B, 256, h, w)
  for (EncoderStage& s : trunk_) h = s->forward(h);
  return fc_->forward(h.mean({2, 3}));
}

ColourspaceImpl::ColourspaceImpl(ImageTransform kind, int64_t encoder_width,
                                 int64_t encoder_height)
    : kind_(kind) {
  if (kind_ == ImageTransform::kSumLog) {
    a_tilde_ = register_parameter("a_tilde", at::empty({3}).uniform_(-0.2, 0.2));
    return;
  }
  encoder_ = register_module("encoder", PairEncoder(encoder_width, encoder_height));
  if (kind_ == ImageTransform::kMlpE) {
    const int64_t widths[] = {6, 16, 16, 16, 16, 16, 1};
    for (int i = 0; i < 6; ++i) {
      mlp_.push_back(register_module(
          "mlp" + std::to_string(i),
          torch::nn::Conv2d(torch::nn::Conv2dOptions(widths[i], widths[i + 1], 1))));
      if (i < 5) mlp_act_.push_back(register_module("act" + std::to_string(i), torch::nn::PReLU()));
    }
  }
}

at::Tensor ColourspaceImpl::Mlp(const at::Tensor& rgb, const at::Tensor& e) {
  at::Tensor eb = e.view({e.size(0), 3, 1, 1}).expand({e.size(0), 3, rgb.size(2), rgb.size(3)});
  at::Tensor h = at::cat({rgb, eb}, 1);
  for (size_t i = 0; i < mlp_.size(); ++i) {
    h = mlp_[i]->forward(h);
    if (i < mlp_act_.size()) h = mlp_act_[i]->forward(h);
  }
  return h;
}

GreyPair ColourspaceImpl::forward(const at::Tensor& source, const at::Tensor& target) {
  GreyPair out;
  if (kind_ == ImageTransform::kMlpE) {
    at::Tensor e = encoder_->forward(source, target);
    out.coefficients = e;
    out.source = PostProcessGrey(Mlp(source, e));
    out.target = PostProcessGrey(Mlp(target, e));
    return out;
  }
  at::Tensor a_tilde = kind_ == ImageTransform::kSumLog ? a_tilde_
                                                        : encoder_->forward(source, target);
  at::Tensor a = a_tilde / (a_tilde.abs().sum(-1, /*keepdim=*/true) + 1e-8);
  out.coefficients = a;
  out.source = PostProcessGrey(SumLogImage(source, a));
  out.target = PostProcessGrey(SumLogImage(target, a));
  return out;
}

StatusOr<Colourspace> MakeColourspace(ImageTransform kind) {
  if (kind != ImageTransform::kSumLog && kind != ImageTransform::kSumLogE &&
      kind != ImageTransform::kMlpE) {
    return InvalidArgumentError("colourspace: kind must be sumlog, sumlog-e or mlp-e");
  }
  return Colourspace(kind);
}

}  // namespace noctua
