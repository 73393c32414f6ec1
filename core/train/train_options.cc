#include "core/train/train_options.h"

#include <cmath>

#include <fmt/format.h>

namespace noctua {
namespace {
Status NonNegative(const char* field, double v) {
  if (!std::isfinite(v) || v < 0) {
    return InvalidArgumentError(fmt::format("{}: must be finite and >= 0 (got {})", field, v));
  }
  return Status::Ok();
}
}  // namespace

void LossWeights::VisitFields(FieldVisitor& v) {
  v.Field("style", style, "lambda_1, style (Gram) loss");
  v.Field("content", content, "lambda_2, content loss");
  v.Field("pose", pose, "lambda_3, pose loss");
  v.Field("keypoint", keypoint, "lambda_4, keypoint loss");
  v.Field("rotation", rotation, "lambda of the rotation term inside the pose loss");
  v.Field("surf", surf, "transnet-surf: weight of the dense SURF L1 loss");
  v.Field("match", match,
          "matching loss (-log p of the true correspondence; not in the paper; 0: off), "
          "wherever the keypoint loss is");
}

Status TrainOptions::Validate() const {
  NOCTUA_RETURN_IF_ERROR(NonNegative("train.weights.style", weights.style));
  NOCTUA_RETURN_IF_ERROR(NonNegative("train.weights.content", weights.content));
  NOCTUA_RETURN_IF_ERROR(NonNegative("train.weights.pose", weights.pose));
  NOCTUA_RETURN_IF_ERROR(NonNegative("train.weights.keypoint", weights.keypoint));
  NOCTUA_RETURN_IF_ERROR(NonNegative("train.weights.rotation", weights.rotation));
  NOCTUA_RETURN_IF_ERROR(NonNegative("train.weights.surf", weights.surf));
  NOCTUA_RETURN_IF_ERROR(NonNegative("train.weights.match", weights.match));
  if (!std::isfinite(learning_rate) || learning_rate <= 0) {
    return InvalidArgumentError("train.learning_rate: must be finite and > 0");
  }
  if (epochs < 1) return InvalidArgumentError("train.epochs: must be >= 1");
  if (batch_size < 1) return InvalidArgumentError("train.batch_size: must be >= 1");
  NOCTUA_RETURN_IF_ERROR(NonNegative("train.grad_clip_norm", grad_clip_norm));
  if (keypoint_only_epochs < 0) {
    return InvalidArgumentError("train.keypoint_only_epochs: must be >= 0");
  }
  if (transnet_warmup_steps < 0) {
    return InvalidArgumentError("train.transnet_warmup_steps: must be >= 0");
  }
  if (!std::isfinite(outlier_tolerance) || outlier_tolerance <= 0) {
    return InvalidArgumentError("train.outlier_tolerance: must be finite and > 0");
  }
  if (min_inliers < 3) return InvalidArgumentError("train.min_inliers: must be >= 3");
  if (!std::isfinite(visibility_tolerance) || visibility_tolerance <= 0) {
    return InvalidArgumentError("train.visibility_tolerance: must be finite and > 0");
  }
  if (!std::isfinite(match_temperature) || match_temperature <= 0) {
    return InvalidArgumentError("train.match_temperature: must be finite and > 0");
  }
  if (precision != "float32" && precision != "bf16") {
    return InvalidArgumentError(
        "train.precision: must be \"float32\" or \"bf16\" (got \"" + precision + "\")");
  }
  return Status::Ok();
}

void TrainOptions::VisitFields(FieldVisitor& v) {
  v.Nested("weights", weights, "loss weights");
  v.Field("learning_rate", learning_rate, "Adam learning rate");
  v.Field("epochs", epochs, "passes over the training pairs");
  v.Field("batch_size", batch_size, "pairs per optimiser step, across all workers");
  v.Field("grad_clip_norm", grad_clip_norm, "clip the gradient norm to this (0: off)");
  v.Field("keypoint_only_epochs", keypoint_only_epochs,
          "warm-up epochs with the keypoint loss only");
  v.Field("transnet_warmup_steps", transnet_warmup_steps,
          "first steps of a stage that trains TransNet: L1 to the target with its source's "
          "brightness and contrast only (0: the paper's random start)");
  v.Field("outlier_tolerance", outlier_tolerance,
          "ground-truth outlier rejection tolerance, in the unit of models.outlier_check "
          "(stereo, 2d: pixels; planar, 3d: metres; the public code: planar 3.0)");
  v.Field("min_inliers", min_inliers, "skip a pair with fewer ground-truth inliers");
  v.Field("visibility_tolerance", visibility_tolerance,
          "keypoint supervision 'visible': disparity agreement (px) for a true correspondence "
          "to count as unoccluded");
  v.Field("match_temperature", match_temperature, "soft-matcher softmax temperature tau");
  v.Field("precision", precision,
          "float32, or bf16: autocast the networks' convolutions on CUDA (rest float32)");
  v.Field("seed", seed, "seed for initialisation and shuffling");
}

}  // namespace noctua
