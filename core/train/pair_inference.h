// Inference on batched image pairs with a ModelBundle: the transform, the features, matching
// and RANSAC, for every learned method (FeatNet features, or SURF behind TransNet for
// transnet-surf). Used by validation during training and by the learned Localizer.
// Thread-safety: not synchronised (the bundle's modules are run in eval mode).
#ifndef NOCTUA_CORE_TRAIN_PAIR_INFERENCE_H_
#define NOCTUA_CORE_TRAIN_PAIR_INFERENCE_H_

#include <vector>

#include <ATen/core/Tensor.h>
#include <Eigen/Core>

#include "core/config/config.h"
#include "core/geometry/frames.h"
#include "core/geometry/ransac.h"
#include "core/train/model_bundle.h"

namespace noctua {

struct PairInference {
  RansacOutcome outcome = RansacOutcome::kTooFewPoints;
  RelativePose T_target_source;  // identity unless localized
  int inliers = 0;
  int candidates = 0;
  std::vector<Eigen::Vector2d> source_points, target_points;  // matched pixels
  std::vector<uint8_t> inlier_mask;
  bool localized() const { return outcome == RansacOutcome::kSuccess; }
};

struct PairInferenceInputs {
  at::Tensor source_left, target_left;            // (B, 3, H, W) RGB [0, 1]
  at::Tensor source_disparity, target_disparity;  // (B, H, W)
  StereoCalibration calibration;                  // at this image size, shared by the batch
};

// Runs under NoGradGuard, in eval mode, on the bundle's device.
StatusOr<std::vector<PairInference>> InferPairs(ModelBundle& bundle,
                                                const PairInferenceInputs& inputs,
                                                const NoctuaConfig& config,
                                                const RansacOptions& ransac);

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_PAIR_INFERENCE_H_
