#include "core/train/training_step.h"

#include <optional>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <torch/nn/utils/clip_grad.h>

#include "core/features/dense_surf_torch.h"
#include "core/inference/module_state.h"
#include "core/models/autocast.h"
#include "core/models/pair_pipeline.h"

namespace noctua {
namespace {

void SetRequiresGrad(const std::vector<at::Tensor>& params, bool on) {
  for (const at::Tensor& p : params) {
    at::Tensor t = p;
    t.set_requires_grad(on);
  }
}

// `image` (B, 3, H, W) with each image's brightness and contrast (mean and standard deviation
// over its channels and pixels) replaced by those of the same image of `like`, in [0, 1].
// TransNet cannot do better than this: instance norm after its first convolution makes its
// output blind to its input's brightness and contrast.
at::Tensor WithBrightnessOf(const at::Tensor& image, const at::Tensor& like) {
  auto stats = [](const at::Tensor& x) {
    const at::Tensor flat = x.flatten(1);
    return std::make_pair(flat.mean(1).view({-1, 1, 1, 1}),
                          flat.std(1, /*unbiased=*/false).view({-1, 1, 1, 1}));
  };
  const auto [m, s] = stats(image);
  const auto [m_like, s_like] = stats(like);
  return ((image - m) / (s + 1e-6) * s_like + m_like).clamp(0, 1);
}

}  // namespace

StatusOr<StereoCalibration> BatchCalibration(const at::Tensor& calib) {
  if (!calib.defined() || calib.dim() != 2 || calib.size(1) != 5 || calib.size(0) < 1) {
    return InvalidArgumentError("batch calibration must be (N, 5)");
  }
  at::Tensor c = calib.to(at::kCPU, at::kDouble).contiguous();
  if (!at::equal(c, c[0].unsqueeze(0).expand_as(c))) {
    return InvalidArgumentError("batch mixes calibrations; batches must share one camera");
  }
  auto a = c.accessor<double, 2>();
  StereoCalibration out;
  out.fu = a[0][0];
  out.fv = a[0][1];
  out.cu = a[0][2];
  out.cv = a[0][3];
  out.baseline = a[0][4];
  NOCTUA_RETURN_IF_ERROR(out.Validate().WithContext("batch"));
  return out;
}

StatusOr<std::unique_ptr<StageTrainer>> StageTrainer::Create(ModelBundle* bundle, int stage,
                                                             const NoctuaConfig& config) {
  const MethodInfo& info = bundle->info();
  if (stage < 0 || stage >= info.num_stages) {
    return InvalidArgumentError(fmt::format("method {} has {} training stage(s), not stage {}",
                                            info.name, info.num_stages, stage));
  }
  NOCTUA_ASSIGN_OR_RETURN(CameraMounting mount, config.camera.Mounting());
  auto t = std::unique_ptr<StageTrainer>(
      new StageTrainer(bundle, stage, info.stages[stage], config));
  t->T_sv_ = mount.T_sv();
  if (t->params_.empty()) {
    return InvalidArgumentError(
        fmt::format("method {} stage {} has no parameters to train", info.name, stage));
  }
  return t;
}

StageTrainer::StageTrainer(ModelBundle* bundle, int stage, const TrainingStage& info,
                           const NoctuaConfig& config)
    : bundle_(bundle), stage_(stage), info_(info), config_(config) {
  // Freeze everything, then thaw what this stage trains.
  TrainingStage all;
  all.train_transform = all.train_featnet = true;
  SetRequiresGrad(bundle_->StageParameters(all), false);
  params_ = bundle_->StageParameters(info_);
  SetRequiresGrad(params_, true);
  optimizer_ = std::make_unique<torch::optim::Adam>(
      params_, torch::optim::AdamOptions(config_.train.learning_rate));
}

void StageTrainer::ZeroGrad() { optimizer_->zero_grad(); }

bool StageTrainer::HasTransNetWarmup() const {
  return config_.train.transnet_warmup_steps > 0 && info_.train_transform && bundle_->transnet;
}

bool StageTrainer::InTransNetWarmup() const {
  if (!HasTransNetWarmup()) return false;
  const std::vector<at::Tensor> p = bundle_->transnet->parameters();
  return !p.empty() && AdamSteps(*optimizer_, p[0]) < config_.train.transnet_warmup_steps;
}

void StageTrainer::Step(double gradient_scale) {
  torch::NoGradGuard no_grad;
  if (InTransNetWarmup() && info_.train_featnet && bundle_->featnet) {
    for (at::Tensor& p : bundle_->featnet->parameters()) p.mutable_grad() = at::Tensor();
  }
  if (gradient_scale != 1.0) {
    for (at::Tensor& p : params_) {
      if (p.grad().defined()) p.mutable_grad().mul_(gradient_scale);
    }
  }
  if (config_.train.grad_clip_norm > 0) {
    torch::nn::utils::clip_grad_norm_(params_, config_.train.grad_clip_norm);
  }
  optimizer_->step();
}

StatusOr<StepLosses> StageTrainer::WarmupForwardBackward(const PairBatch& batch,
                                                         double loss_scale) {
  const at::Device dev = bundle_->device;
  const at::Tensor src = batch.source_left.to(dev);
  const at::Tensor tgt = batch.target_left.to(dev);
  bundle_->SetTraining(true);
  std::optional<AutocastScope> bf16;
  if (config_.train.precision == "bf16" && dev.is_cuda()) bf16.emplace(true);
  const at::Tensor out = bundle_->transnet->forward(tgt);
  bf16.reset();
  const at::Tensor loss = (out.to(at::kFloat) - WithBrightnessOf(tgt, src)).abs().mean();
  StepLosses result;
  result.pairs = src.size(0);
  result.total = loss.item<double>();
  result.terms["transnet_warmup"] = result.total;
  if (!std::isfinite(result.total)) {
    return InternalError(fmt::format("non-finite TransNet warm-up loss {}", result.total));
  }
  (loss_scale == 1.0 ? loss : loss * loss_scale).backward();
  result.has_gradient = true;
  return result;
}

StatusOr<StepLosses> StageTrainer::ForwardBackward(const PairBatch& batch, bool pose_enabled,
                                                   double loss_scale) {
  if (InTransNetWarmup()) return WarmupForwardBackward(batch, loss_scale);
  const at::Device dev = bundle_->device;
  const LossSet& L = info_.losses;
  const bool features = L.pose || L.keypoint;
  const at::Tensor src = batch.source_left.to(dev);
  const at::Tensor tgt = batch.target_left.to(dev);
  bundle_->SetTraining(true);
  // bf16 autocast covers the networks (and the loss network); the models return float32
  // heads and images, and the matcher, geometry and SVD below run outside the scope.
  std::optional<AutocastScope> bf16;
  if (config_.train.precision == "bf16" && dev.is_cuda()) bf16.emplace(true);
  NOCTUA_ASSIGN_OR_RETURN(PairForward f, ForwardPair(*bundle_, src, tgt, features));

  const auto& w = config_.train.weights;
  StepLosses out;
  out.pairs = src.size(0);
  at::Tensor total = at::zeros({}, src.options());
  bool any = false;
  if (L.style || L.content) {
    if (!bundle_->loss_network || !f.transformed.defined()) {
      return FailedPreconditionError("perceptual losses need TransNet and the loss network");
    }
    NOCTUA_ASSIGN_OR_RETURN(PerceptualLosses p,
                            ComputePerceptualLosses(*bundle_->loss_network, f.transformed, tgt,
                                                    src, config_.models.style_power));
    if (L.style) {
      total = total + w.style * p.style;
      out.terms["style"] = p.style.item<double>();
    }
    if (L.content) {
      total = total + w.content * p.content;
      out.terms["content"] = p.content.item<double>();
    }
    any = true;
  }
  bf16.reset();
  if (L.surf) {
    if (!f.transformed.defined()) return FailedPreconditionError("the SURF loss needs TransNet");
    const DenseSurfOptions& surf = config_.features.dense_surf;
    NOCTUA_ASSIGN_OR_RETURN(
        DenseSurfLoss d,
        DenseSurfL1Loss(f.transformed, surf.reference == "source" ? src : tgt, surf));
    total = total + w.surf * d.total;
    out.terms["surf"] = d.total.item<double>();
    any = true;
  }
  if (features) {
    NOCTUA_ASSIGN_OR_RETURN(StereoCalibration calib, BatchCalibration(batch.calibration));
    NOCTUA_ASSIGN_OR_RETURN(
        StereoCamera camera,
        StereoCamera::Create(calib, config_.camera.min_depth, config_.camera.max_depth));
    MatcherOptions matcher;
    matcher.temperature = config_.train.match_temperature;
    matcher.chunk_pixels = config_.models.matcher_chunk_pixels;
    NOCTUA_ASSIGN_OR_RETURN(
        PairMatches m, MatchPair(f.source, f.target, batch.source_disparity.to(dev),
                                 batch.target_disparity.to(dev), camera, matcher));
    FeatureLossOptions fo;
    fo.inliers.check = config_.models.Outliers();
    fo.inliers.tolerance = config_.train.outlier_tolerance;
    fo.inliers.min_inliers = config_.train.min_inliers;
    fo.reduction = config_.models.Reduction();
    fo.keypoint = config_.models.KeypointError();
    fo.supervision = config_.models.KeypointMatches();
    fo.visibility_tolerance = config_.train.visibility_tolerance;
    fo.rotation_weight = w.rotation;
    fo.pose = pose_enabled && L.pose;
    NOCTUA_ASSIGN_OR_RETURN(FeatureLosses fl,
                            ComputeFeatureLosses(m, batch.T_ts.to(dev), T_sv_, calib, fo));
    out.usable_pairs = fl.num_usable;
    out.mean_inliers = fl.inliers.num_inliers.to(at::kDouble).mean().item<double>();
    out.mean_supervised = fl.supervised.sum(1).to(at::kDouble).mean().item<double>();
    if (fl.num_usable > 0) {
      if (L.keypoint) {
        total = total + w.keypoint * fl.keypoint;
        out.terms["keypoint"] = fl.keypoint.item<double>();
        if (w.match > 0) {
          total = total + w.match * fl.match;
          out.terms["match"] = fl.match.item<double>();
        }
      }
      if (fo.pose) {
        total = total + w.pose * fl.pose;
        out.terms["pose"] = fl.pose.item<double>();
      }
      any = true;
    }
  }
  out.total = total.item<double>();
  if (!std::isfinite(out.total)) {
    return InternalError(fmt::format("non-finite loss {} (terms: style/content/surf/kp/pose)",
                                     out.total));
  }
  if (any && total.requires_grad()) {
    (loss_scale == 1.0 ? total : total * loss_scale).backward();
    out.has_gradient = true;
  }
  return out;
}

}  // namespace noctua
