// Inference on batched image pairs with a ModelBundle: the transform, the features, matching
// and RANSAC, for every learned method (FeatNet features, or SURF behind TransNet for
// transnet-surf). Used by validation during training and by the learned Localizer.
// Thread-safety: not synchronised (the bundle's modules are run in eval mode).
#ifndef NOCTUA_CORE_INFERENCE_PAIR_INFERENCE_H_
#define NOCTUA_CORE_INFERENCE_PAIR_INFERENCE_H_

#include <vector>

#include <ATen/core/Tensor.h>
#include <Eigen/Core>

#include "core/config/config.h"
#include "core/geometry/frames.h"
#include "core/geometry/pose_estimate.h"
#include "core/geometry/ransac.h"
#include "core/geometry/stereo_camera.h"
#include "core/inference/model_bundle.h"

namespace noctua {

struct PairInferenceInputs {
  at::Tensor source_left, target_left;            // (B, 3, H, W) RGB [0, 1]
  at::Tensor source_disparity, target_disparity;  // (B, H, W)
  StereoCalibration calibration;                  // at this image size, shared by the batch
  // Optional: the source images' features from InferSourceFeatures, used instead of running
  // FeatNet on source_left (which may then be undefined). Not owned.
  const FeatNetOutput* source_features = nullptr;
};

// True when the bundle's source features do not depend on the target image, so that a map
// keyframe's features can be computed once (InferSourceFeatures): FeatNet methods without a
// colourspace transform (SumLog-E and MLP-E encode the pair jointly; SumLog is left out with
// them for simplicity).
bool SourceFeaturesReusable(const ModelBundle& bundle);

// FeatNet on source images (B, 3, H, W) without the target: keypoints, keypoint descriptors
// and keypoint scores (the dense maps are dropped). FAILED_PRECONDITION when
// !SourceFeaturesReusable(bundle). Under NoGradGuard, in eval mode, at config.inference's
// precision.
StatusOr<FeatNetOutput> InferSourceFeatures(ModelBundle& bundle, const at::Tensor& source_left,
                                            const NoctuaConfig& config);

// Where InferPairs spent its time (milliseconds, wall clock). On a CUDA device the stages
// are separated by device synchronisations, only when timings are asked for.
struct InferTimings {
  double networks_ms = 0;  // the transform and FeatNet on both images
  double matching_ms = 0;  // dense soft matching and stereo back-projection (transnet-surf:
                           // SURF's detection, description and ratio-test matching, on the CPU)
  double ransac_ms = 0;    // RANSAC and the weighted SVD pose
};

// Runs under NoGradGuard, in eval mode, on the bundle's device, the networks at
// config.inference.precision. `timings` may be null.
StatusOr<std::vector<PoseEstimate>> InferPairs(ModelBundle& bundle,
                                                const PairInferenceInputs& inputs,
                                                const NoctuaConfig& config,
                                                const RansacOptions& ransac,
                                                InferTimings* timings = nullptr);

// How far each match of `pair` lands from the truth, in target pixels: for each source point
// whose disparity (nearest pixel of `source_disparity`, (H, W)) is valid for `camera`, the
// distance between its matched target pixel and the projection of T_ts p_s. Points whose
// true position is behind the target camera are skipped. A diagnostic of the matcher that
// needs no RANSAC: learning_curve and the learning tests follow it.
std::vector<double> TrueMatchErrors(const PoseEstimate& pair, const at::Tensor& source_disparity,
                                    const SE3& T_ts, const StereoCamera& camera);

}  // namespace noctua

#endif  // NOCTUA_CORE_INFERENCE_PAIR_INFERENCE_H_
