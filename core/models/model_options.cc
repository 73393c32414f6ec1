#include "core/models/model_options.h"

#include <fmt/format.h>

namespace noctua {
namespace {

template <typename E, size_t N>
StatusOr<E> ParseEnum(std::string_view what, std::string_view s,
                      const std::pair<std::string_view, E> (&table)[N]) {
  std::string names;
  for (const auto& [name, value] : table) {
    if (s == name) return value;
    names += (names.empty() ? "" : ", ") + std::string(name);
  }
  return InvalidArgumentError(fmt::format("unknown {} '{}' (expected one of: {})", what, s, names));
}

template <typename E, size_t N>
std::string_view EnumName(E e, const std::pair<std::string_view, E> (&table)[N]) {
  for (const auto& [name, value] : table) {
    if (value == e) return name;
  }
  return "?";
}

constexpr std::pair<std::string_view, TransNetOutput> kTransNetOutputs[] = {
    {"sigmoid", TransNetOutput::kSigmoid}, {"clamp", TransNetOutput::kClamp}};
constexpr std::pair<std::string_view, ScoreActivation> kScores[] = {
    {"sigmoid", ScoreActivation::kSigmoid}, {"image-softmax", ScoreActivation::kImageSoftmax}};
constexpr std::pair<std::string_view, DescriptorNorm> kDescriptorNorms[] = {
    {"image", DescriptorNorm::kImage}, {"none", DescriptorNorm::kNone}};
constexpr std::pair<std::string_view, DecoderNorm> kDecoderNorms[] = {
    {"instance", DecoderNorm::kInstance}, {"batch", DecoderNorm::kBatch}};
constexpr std::pair<std::string_view, LossReduction> kReductions[] = {
    {"mean", LossReduction::kMean}, {"sum", LossReduction::kSum}};
constexpr std::pair<std::string_view, KeypointLoss> kKeypointLosses[] = {
    {"reprojection", KeypointLoss::kReprojection}, {"3d", KeypointLoss::k3d}};
constexpr std::pair<std::string_view, KeypointSupervision> kSupervisions[] = {
    {"visible", KeypointSupervision::kVisible}, {"inliers", KeypointSupervision::kInliers}};
constexpr std::pair<std::string_view, OutlierCheck> kOutlierChecks[] = {
    {"stereo", OutlierCheck::kStereo}, {"planar", OutlierCheck::kPlanar},
    {"3d", OutlierCheck::k3d},         {"2d", OutlierCheck::k2d}};

}  // namespace

StatusOr<TransNetOutput> ParseTransNetOutput(std::string_view s) {
  return ParseEnum("TransNet output", s, kTransNetOutputs);
}
StatusOr<ScoreActivation> ParseScoreActivation(std::string_view s) {
  return ParseEnum("score activation", s, kScores);
}
StatusOr<DescriptorNorm> ParseDescriptorNorm(std::string_view s) {
  return ParseEnum("descriptor norm", s, kDescriptorNorms);
}
StatusOr<DecoderNorm> ParseDecoderNorm(std::string_view s) {
  return ParseEnum("decoder norm", s, kDecoderNorms);
}
StatusOr<LossReduction> ParseLossReduction(std::string_view s) {
  return ParseEnum("loss reduction", s, kReductions);
}
StatusOr<KeypointLoss> ParseKeypointLoss(std::string_view s) {
  return ParseEnum("keypoint loss", s, kKeypointLosses);
}
StatusOr<KeypointSupervision> ParseKeypointSupervision(std::string_view s) {
  return ParseEnum("keypoint supervision", s, kSupervisions);
}
StatusOr<OutlierCheck> ParseOutlierCheck(std::string_view s) {
  return ParseEnum("outlier check", s, kOutlierChecks);
}
std::string_view TransNetOutputName(TransNetOutput v) { return EnumName(v, kTransNetOutputs); }
std::string_view ScoreActivationName(ScoreActivation v) { return EnumName(v, kScores); }
std::string_view DescriptorNormName(DescriptorNorm v) { return EnumName(v, kDescriptorNorms); }
std::string_view DecoderNormName(DecoderNorm v) { return EnumName(v, kDecoderNorms); }
std::string_view LossReductionName(LossReduction v) { return EnumName(v, kReductions); }
std::string_view KeypointLossName(KeypointLoss v) { return EnumName(v, kKeypointLosses); }
std::string_view KeypointSupervisionName(KeypointSupervision v) {
  return EnumName(v, kSupervisions);
}
std::string_view OutlierCheckName(OutlierCheck v) { return EnumName(v, kOutlierChecks); }

void Vgg16Options::VisitFields(FieldVisitor& v) {
  v.Field("weights", weights,
          "VGG16 ImageNet weights from tools/convert_vgg16.py; empty: random fallback");
  v.Field("fallback_seed", fallback_seed, "seed of the random loss network without weights");
}

Status ModelOptions::Validate() const {
  NOCTUA_RETURN_IF_ERROR(
      ParseTransNetOutput(transnet_output).status().WithContext("models.transnet_output"));
  NOCTUA_RETURN_IF_ERROR(
      ParseScoreActivation(featnet_score).status().WithContext("models.featnet_score"));
  NOCTUA_RETURN_IF_ERROR(
      ParseDescriptorNorm(descriptor_norm).status().WithContext("models.descriptor_norm"));
  NOCTUA_RETURN_IF_ERROR(
      ParseDecoderNorm(decoder_norm).status().WithContext("models.decoder_norm"));
  NOCTUA_RETURN_IF_ERROR(
      ParseLossReduction(loss_reduction).status().WithContext("models.loss_reduction"));
  NOCTUA_RETURN_IF_ERROR(
      ParseKeypointLoss(keypoint_loss).status().WithContext("models.keypoint_loss"));
  NOCTUA_RETURN_IF_ERROR(ParseKeypointSupervision(keypoint_supervision)
                             .status()
                             .WithContext("models.keypoint_supervision"));
  NOCTUA_RETURN_IF_ERROR(
      ParseOutlierCheck(outlier_check).status().WithContext("models.outlier_check"));
  if (style_power != 1 && style_power != 2) {
    return InvalidArgumentError(
        fmt::format("models.style_power: must be 1 or 2 (got {})", style_power));
  }
  if (matcher_chunk_pixels < 0) {
    return InvalidArgumentError("models.matcher_chunk_pixels: must be >= 0");
  }
  if (recompute != "none" && recompute != "decoders" && recompute != "all") {
    return InvalidArgumentError(fmt::format(
        "models.recompute: must be none, decoders or all (got '{}')", recompute));
  }
  return Status::Ok();
}

void ModelOptions::VisitFields(FieldVisitor& v) {
  v.Field("transnet_output", transnet_output,
          "TransNet's last layer into [0, 1]: sigmoid (squash) or clamp");
  v.Field("featnet_score", featnet_score, "FeatNet scores: sigmoid or image-softmax");
  v.Field("descriptor_norm", descriptor_norm,
          "dense descriptors before matching: image (each channel standardised over the image, "
          "then each descriptor) or none (each descriptor only, the public code)");
  v.Field("decoder_norm", decoder_norm,
          "FeatNet decoder normalisation: instance (per image, the same in training and at "
          "inference) or batch (the paper's)");
  v.Field("style_power", style_power,
          "style loss: power of the Frobenius norm per layer (1: paper, 2: Johnson et al.)");
  v.Field("keypoint_loss", keypoint_loss,
          "keypoint loss error: reprojection (pixels in the target image) or 3d (metres, the "
          "paper's)");
  v.Field("keypoint_supervision", keypoint_supervision,
          "matches the keypoint loss supervises: visible (every match whose true "
          "correspondence is in view and unoccluded, Huber) or inliers (the paper's)");
  v.Field("loss_reduction", loss_reduction,
          "keypoint and pose losses: mean (public code) or sum (paper's equations)");
  v.Field("outlier_check", outlier_check,
          "ground-truth outlier rejection: stereo ((u, v, d) reprojection, px; depth-aware), "
          "planar (vehicle x-y, m; public with 3 m), 3d (m) or 2d (px)");
  v.Field("matcher_chunk_pixels", matcher_chunk_pixels,
          "target pixels per chunk of the dense soft matcher (0: one full matrix)");
  v.Field("recompute", recompute,
          "recompute activations in backward to save memory: none, decoders (FeatNet's) "
          "or all (also the VGG16 blocks of the encoder and the loss network)");
  v.Nested("vgg", vgg, "VGG16 weights for the loss network and the FeatNet encoder");
}

TransNetOutput ModelOptions::TransNetOutputMode() const {
  return ParseTransNetOutput(transnet_output).value_or(TransNetOutput::kSigmoid);
}
ScoreActivation ModelOptions::FeatNetScore() const {
  return ParseScoreActivation(featnet_score).value_or(ScoreActivation::kSigmoid);
}
DescriptorNorm ModelOptions::Descriptors() const {
  return ParseDescriptorNorm(descriptor_norm).value_or(DescriptorNorm::kImage);
}
KeypointLoss ModelOptions::KeypointError() const {
  return ParseKeypointLoss(keypoint_loss).value_or(KeypointLoss::kReprojection);
}
KeypointSupervision ModelOptions::KeypointMatches() const {
  return ParseKeypointSupervision(keypoint_supervision).value_or(KeypointSupervision::kVisible);
}
DecoderNorm ModelOptions::DecoderNormalisation() const {
  return ParseDecoderNorm(decoder_norm).value_or(DecoderNorm::kInstance);
}
FeatNetOptions ModelOptions::FeatNet() const {
  return {FeatNetScore(), Descriptors(), DecoderNormalisation()};
}
LossReduction ModelOptions::Reduction() const {
  return ParseLossReduction(loss_reduction).value_or(LossReduction::kMean);
}
OutlierCheck ModelOptions::Outliers() const {
  return ParseOutlierCheck(outlier_check).value_or(OutlierCheck::kStereo);
}

Status InferenceOptions::Validate() const {
  if (disparity != "sgbm" && disparity != "block-matching") {
    return InvalidArgumentError(fmt::format(
        "inference.disparity: must be sgbm or block-matching (got '{}')", disparity));
  }
  if (block_size < 3 || block_size % 2 == 0) {
    return InvalidArgumentError(
        fmt::format("inference.block_size: must be odd and >= 3 (got {})", block_size));
  }
  if (uniqueness_ratio < 0 || uniqueness_ratio >= 100) {
    return InvalidArgumentError(fmt::format(
        "inference.uniqueness_ratio: must be in [0, 100) (got {})", uniqueness_ratio));
  }
  if (precision != "float32" && precision != "bf16") {
    return InvalidArgumentError(
        fmt::format("inference.precision: must be float32 or bf16 (got '{}')", precision));
  }
  if (batch_max < 1 || batch_max > 256) {
    return InvalidArgumentError(
        fmt::format("inference.batch_max: must be in [1, 256] (got {})", batch_max));
  }
  if (batch_wait_us < 0 || batch_wait_us > 1000000) {
    return InvalidArgumentError(fmt::format(
        "inference.batch_wait_us: must be in [0, 1000000] (got {})", batch_wait_us));
  }
  if (match_weights != "scores" && match_weights != "zncc" && match_weights != "uniform") {
    return InvalidArgumentError(fmt::format(
        "inference.match_weights: must be scores, zncc or uniform (got '{}')", match_weights));
  }
  return Status::Ok();
}

void InferenceOptions::VisitFields(FieldVisitor& v) {
  v.Field("disparity", disparity,
          "disparity of each frame: sgbm (OpenCV, CPU) or block-matching (tensor ops on the "
          "model's device)");
  v.Field("block_size", block_size, "block matching: window side in pixels (odd)");
  v.Field("uniqueness_ratio", uniqueness_ratio,
          "block matching: the best cost must beat the second best by this percentage");
  v.Field("lr_max_diff", lr_max_diff, "block matching: left-right check in pixels (< 0: off)");
  v.Field("precision", precision, "networks at inference: float32 or bf16 (CUDA autocast)");
  v.Field("cache_source_features", cache_source_features,
          "a prepared source keyframe keeps its FeatNet keypoints, descriptors and scores");
  v.Field("batch_max", batch_max,
          "LocalizePair: concurrent requests matched as one network batch of up to this many "
          "pairs (1: off)");
  v.Field("batch_wait_us", batch_wait_us,
          "LocalizePair: how long a batch that is not full waits for more requests (0: none)");
  v.Field("match_weights", match_weights,
          "what a match weighs in RANSAC: scores (the paper: 0.5 (zncc + 1) x both keypoint "
          "scores), zncc (0.5 (zncc + 1)) or uniform");
}

}  // namespace noctua
