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

// Where InferPairs spent its time (milliseconds, wall clock). On a CUDA device the stages
// are separated by device synchronisations, only when timings are asked for.
struct InferTimings {
  double networks_ms = 0;  // the transform and FeatNet on both images
  double matching_ms = 0;  // dense soft matching and stereo back-projection
  double ransac_ms = 0;    // RANSAC and the weighted SVD pose (classical matching included
                           // for transnet-surf)
};

// Runs under NoGradGuard, in eval mode, on the bundle's device. `timings` may be null.
StatusOr<std::vector<PairInference>> InferPairs(ModelBundle& bundle,
                                                const PairInferenceInputs& inputs,
                                                const NoctuaConfig& config,
                                                const RansacOptions& ransac,
                                                InferTimings* timings = nullptr);

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_PAIR_INFERENCE_H_
