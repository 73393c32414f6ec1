#include "core/models/featnet.h"

#include <optional>
#include <string>

#include <ATen/ATen.h>

#include "core/models/autocast.h"
#include "core/models/feature_ops.h"
#include "core/models/recompute.h"

namespace noctua {

UpBlockImpl::UpBlockImpl(int64_t in_channels, int64_t out_channels, int num_convs,
                         DecoderNorm norm) {
  int64_t in = in_channels;
  for (int i = 0; i < num_convs; ++i) {
    const std::string s = std::to_string(i);
    convs_.push_back(register_module(
        "conv" + s,
        torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out_channels, 3).padding(1).bias(false))));
    if (norm == DecoderNorm::kBatch) {
      batch_norms_.push_back(register_module("bn" + s, torch::nn::BatchNorm2d(out_channels)));
    } else {
      instance_norms_.push_back(register_module(
          "in" + s,
          torch::nn::InstanceNorm2d(torch::nn::InstanceNorm2dOptions(out_channels).affine(true))));
    }
    in = out_channels;
  }
}

at::Tensor UpBlockImpl::forward(const at::Tensor& below, const at::Tensor& skip) {
  at::Tensor up = at::upsample_bilinear2d(below, {skip.size(2), skip.size(3)},
                                          /*align_corners=*/false);
  at::Tensor h = at::cat({skip, up}, 1);
  for (size_t i = 0; i < convs_.size(); ++i) {
    h = convs_[i]->forward(h);
    h = batch_norms_.empty() ? instance_norms_[i]->forward(h) : batch_norms_[i]->forward(h);
    h = at::relu(h);
  }
  return h;
}

FeatNetDecoderImpl::FeatNetDecoderImpl(DecoderNorm norm) {
  up1_ = register_module("up1", UpBlock(512 + 512, 512, 3, norm));
  up2_ = register_module("up2", UpBlock(512 + 256, 256, 3, norm));
  up3_ = register_module("up3", UpBlock(256 + 128, 128, 2, norm));
  up4_ = register_module("up4", UpBlock(128 + 64, 64, 2, norm));
  out_ = register_module("out", torch::nn::Conv2d(torch::nn::Conv2dOptions(64, 1, 1)));
}

at::Tensor FeatNetDecoderImpl::forward(const Vgg16Taps& e) {
  at::Tensor h = up1_->forward(e.relu5_3, e.relu4_3);
  h = up2_->forward(h, e.relu3_3);
  h = up3_->forward(h, e.relu2_2);
  h = up4_->forward(h, e.relu1_2);
  return out_->forward(h);
}

FeatNetImpl::FeatNetImpl(const FeatNetOptions& options) : options_(options) {
  // Registered as "encoder" holding "features", so names read "encoder.features.0.weight".
  auto holder = register_module("encoder", std::make_shared<torch::nn::Module>("Encoder"));
  encoder_ = holder->register_module("features", Vgg16Features(5));
  detector_ = register_module("detector", FeatNetDecoder(options.decoder_norm));
  score_decoder_ = register_module("score", FeatNetDecoder(options.decoder_norm));
}

void FeatNetImpl::set_recompute(bool decoders, bool encoder) {
  recompute_decoders_ = decoders;
  encoder_->set_recompute_blocks(encoder);
}

at::Tensor FeatNetImpl::RunDecoder(FeatNetDecoder decoder, const Vgg16Taps& e) {
  if (!recompute_decoders_) return decoder->forward(e);
  // The closure holds the decoder (a shared module handle) until the backward has run.
  FeatNetDecoder d = decoder;
  RecomputeFn fn = [d](const std::vector<at::Tensor>& t) mutable {
    return std::vector<at::Tensor>{d->forward(Vgg16Taps{t[0], t[1], t[2], t[3], t[4]})};
  };
  return Recompute(std::move(fn), {e.relu1_2, e.relu2_2, e.relu3_3, e.relu4_3, e.relu5_3},
                   d->parameters(), d->buffers())[0];
}

at::Tensor DenseDescriptors(const Vgg16Taps& e, int64_t height, int64_t width,
                            DescriptorNorm norm) {
  auto resize = [&](const at::Tensor& t) {
    if (t.size(2) == height && t.size(3) == width) return t;
    return at::upsample_bilinear2d(t, {height, width}, /*align_corners=*/false);
  };
  at::Tensor d =
      at::cat({resize(e.relu1_2), resize(e.relu2_2), resize(e.relu3_3), resize(e.relu4_3)}, 1);
  if (norm == DescriptorNorm::kNone) return d;
  // Per image and channel: zero mean and unit RMS over the pixels (eps as in the matcher).
  at::Tensor centred = d - d.mean({2, 3}, /*keepdim=*/true);
  return centred / (centred.pow(2).mean({2, 3}, /*keepdim=*/true) + 1e-10).sqrt();
}

FeatNetOutput FeatNetImpl::forward(const at::Tensor& x) {
  const int64_t B = x.size(0), H = x.size(2), W = x.size(3);
  Vgg16Taps e = encoder_->forward(x);
  FeatNetOutput out;
  out.detector = RunDecoder(detector_, e);
  at::Tensor s = RunDecoder(score_decoder_, e);
  // Under bf16 autocast (core/models/autocast.h) only the convolutions above run in bf16: the
  // heads below (sub-pixel keypoints, scores, the descriptors the ZNCC matcher compares) run
  // in float32 on float32 copies.
  std::optional<AutocastScope> float32;
  if (AutocastEnabled()) {
    float32.emplace(false);
    auto f = [](const at::Tensor& t) { return t.to(at::kFloat); };
    out.detector = f(out.detector);
    s = f(s);
    e = Vgg16Taps{f(e.relu1_2), f(e.relu2_2), f(e.relu3_3), f(e.relu4_3), e.relu5_3};
  }
  if (options_.score == ScoreActivation::kSigmoid) {
    out.scores = at::sigmoid(s);
  } else {
    at::Tensor p = at::softmax(s.reshape({B, H * W}), 1);
    out.scores = (p / std::get<0>(p.max(1, /*keepdim=*/true))).reshape({B, 1, H, W});
  }
  out.descriptors = DenseDescriptors(e, H, W, options_.descriptors);
  out.keypoints = CellSoftmaxKeypoints(out.detector, kCellSize);
  out.keypoint_descriptors =
      NormaliseDescriptors(SampleBilinear(out.descriptors, out.keypoints), -1);
  out.keypoint_scores = SampleBilinear(out.scores, out.keypoints).squeeze(-1);
  return out;
}

StatusOr<FeatNet> MakeFeatNet(const ResolvedVgg16Weights& weights, const FeatNetOptions& options,
                              uint64_t seed) {
  FeatNet net(options);
  if (weights.info.from_file) {
    NOCTUA_RETURN_IF_ERROR(CopyVgg16Weights(weights.tensors, &net->encoder()));
  } else {
    InitVgg16Standard(&net->encoder(), seed);
  }
  return net;
}

}  // namespace noctua
