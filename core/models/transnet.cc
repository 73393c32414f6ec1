#include "core/models/transnet.h"

#include <string>

#include <ATen/ATen.h>

namespace noctua {

InstanceNormImpl::InstanceNormImpl(int64_t channels) {
  weight = register_parameter("weight", at::ones({channels}));
  bias = register_parameter("bias", at::zeros({channels}));
}

at::Tensor InstanceNormImpl::forward(const at::Tensor& x) {
  // Statistics in float32 also under bf16 autocast (core/models/autocast.h).
  const at::Tensor xf = x.scalar_type() == at::kFloat ? x : x.to(at::kFloat);
  at::Tensor y = at::instance_norm(xf, weight, bias, /*running_mean=*/{}, /*running_var=*/{},
                                   /*use_input_stats=*/true, /*momentum=*/0.1, /*eps=*/1e-5,
                                   /*cudnn_enabled=*/false);
  return y.scalar_type() == x.scalar_type() ? y : y.to(x.scalar_type());
}

ReflectConvImpl::ReflectConvImpl(int64_t in, int64_t out, int64_t kernel, int64_t stride)
    : pad_(kernel / 2) {
  conv = register_module("conv", torch::nn::Conv2d(
                                     torch::nn::Conv2dOptions(in, out, kernel).stride(stride)));
}

at::Tensor ReflectConvImpl::forward(const at::Tensor& x) {
  return conv->forward(at::reflection_pad2d(x, {pad_, pad_, pad_, pad_}));
}

TransNetImpl::TransNetImpl(TransNetOutput output) : output_(output) {
  conv1_ = register_module("conv1", ReflectConv(3, 32, 9, 1));
  in1_ = register_module("in1", InstanceNorm(32));
  conv2_ = register_module("conv2", ReflectConv(32, 64, 3, 2));
  in2_ = register_module("in2", InstanceNorm(64));
  conv3_ = register_module("conv3", ReflectConv(64, 128, 3, 2));
  in3_ = register_module("in3", InstanceNorm(128));
  for (int i = 1; i <= 5; ++i) {
    const std::string p = "res" + std::to_string(i);
    res_conv_a_.push_back(register_module(p + "_conv_a", ReflectConv(128, 128, 3, 1)));
    res_in_a_.push_back(register_module(p + "_in_a", InstanceNorm(128)));
    res_conv_b_.push_back(register_module(p + "_conv_b", ReflectConv(128, 128, 3, 1)));
    res_in_b_.push_back(register_module(p + "_in_b", InstanceNorm(128)));
  }
  up1_ = register_module("up1", ReflectConv(128, 64, 3, 1));
  up1_in_ = register_module("up1_in", InstanceNorm(64));
  up2_ = register_module("up2", ReflectConv(64, 32, 3, 1));
  up2_in_ = register_module("up2_in", InstanceNorm(32));
  out_ = register_module("out", ReflectConv(32, 3, 9, 1));
}

at::Tensor TransNetImpl::forward(const at::Tensor& x) {
  at::Tensor h = at::relu(in1_->forward(conv1_->forward(x)));
  h = at::relu(in2_->forward(conv2_->forward(h)));
  h = at::relu(in3_->forward(conv3_->forward(h)));
  for (size_t i = 0; i < res_conv_a_.size(); ++i) {
    at::Tensor r = at::relu(res_in_a_[i]->forward(res_conv_a_[i]->forward(h)));
    h = h + res_in_b_[i]->forward(res_conv_b_[i]->forward(r));
  }
  h = at::upsample_nearest2d(h, {h.size(2) * 2, h.size(3) * 2});
  h = at::relu(up1_in_->forward(up1_->forward(h)));
  h = at::upsample_nearest2d(h, {h.size(2) * 2, h.size(3) * 2});
  h = at::relu(up2_in_->forward(up2_->forward(h)));
  h = out_->forward(h);
  if (h.scalar_type() != at::kFloat) h = h.to(at::kFloat);  // bf16 autocast: images in float32
  return output_ == TransNetOutput::kClamp ? at::clamp(h, 0.0, 1.0) : at::sigmoid(h);
}

}  // namespace noctua
