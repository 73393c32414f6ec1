// From two FeatNet outputs to matches, 3D points, poses and the feature losses: the part of
// a training step and of localization that follows the networks (docs/models.md, Dense soft
// matcher and weights; Stereo, pose and losses).
//
//   MatchPair            soft matches of the source keypoints in the dense target, 3D points
//                        of both ends from their own disparity, weights (0 where invalid)
//   ComputeFeatureLosses ground-truth inliers, weighted SVD pose of the usable pairs, keypoint
//                        and pose losses (training), and the matching loss: the negative
//                        log-probability the matcher's softmax gives the true correspondence
//                        of each supervised keypoint (MatchLogProbability). The soft arg-max's
//                        own gradient at the truth is proportional to the probability already
//                        there, close to 0 for a wrong match of an untrained network; this
//                        term's is not (docs/training.md, "Learning")
//   RansacPoses          RANSAC on the weighted 3D matches, per pair (inference)
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_MODELS_PAIR_PIPELINE_H_
#define NOCTUA_CORE_MODELS_PAIR_PIPELINE_H_

#include <vector>

#include <ATen/core/Tensor.h>

#include "core/geometry/ransac.h"
#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"
#include "core/geometry/svd_pose_torch.h"
#include "core/models/featnet.h"
#include "core/models/model_options.h"
#include "core/models/pose_losses.h"
#include "core/models/soft_matcher.h"
#include "core/models/stereo_points.h"
#include "core/util/status.h"

namespace noctua {

struct PairMatches {
  at::Tensor source_keypoints;  // (B, N, 2)
  SoftMatches matches;          // target points, descriptors, scores, zncc, raw weights
  StereoPoints source;          // 3D source points (B, N, 3) and validity
  StereoPoints target;          // 3D points at the matched target pixels
  at::Tensor valid;             // (B, N) both ends valid
  at::Tensor weights;           // (B, N) matches.weights, 0 where not valid
  at::Tensor target_disparity;  // (B, 1, H, W) the target's, as given (visibility checks)
  at::Tensor source_descriptors;  // (B, N, C) normalised, as matched (the matching loss)
  at::Tensor target_dense;        // (B, C, H, W) the target's dense descriptors, likewise
  double temperature = 100.0;     // the matcher's tau
};

// source, target: FeatNet outputs of the source (day) and target (night or transformed) left
// images; disparities (B, H, W) or (B, 1, H, W) of each pair; `camera` at the network's image
// size (StereoCalibration::Scaled).
StatusOr<PairMatches> MatchPair(const FeatNetOutput& source, const FeatNetOutput& target,
                                const at::Tensor& source_disparity,
                                const at::Tensor& target_disparity, const StereoCamera& camera,
                                const MatcherOptions& matcher);

struct FeatureLossOptions {
  GroundTruthInlierOptions inliers;
  KeypointSupervision supervision = KeypointSupervision::kVisible;
  double visibility_tolerance = 1.0;  // pixels of disparity (kVisible)
  LossReduction reduction = LossReduction::kMean;
  KeypointLoss keypoint = KeypointLoss::kReprojection;
  double rotation_weight = 10.0;  // lambda of the pose loss (train.weights.rotation)
  bool pose = true;               // false: keypoint loss only (the public warm-up epochs)
};

struct FeatureLosses {
  at::Tensor keypoint;     // scalar: mean over the pairs with supervised matches (or 0)
  at::Tensor match;        // scalar: mean matching loss (nats) over the same pairs (or 0)
  at::Tensor pose;         // scalar: mean over the pose-usable pairs; 0 when options.pose is off
  GroundTruthInliers inliers;  // the pose's (inliers.usable: enough for a pose)
  at::Tensor supervised;   // (B, N) the matches the keypoint loss counts
  BatchedPose estimate;    // (B); the identity where not usable or options.pose is false
  int64_t num_usable = 0;  // pairs with a keypoint or pose term; 0: skip the step
};

// T_ts (B, 4, 4): ground-truth target-from-source transforms; T_sv the camera mounting.
StatusOr<FeatureLosses> ComputeFeatureLosses(const PairMatches& matches, const at::Tensor& T_ts,
                                             const SE3& T_sv, const StereoCalibration& calibration,
                                             const FeatureLossOptions& options);

// RANSAC (core/geometry/ransac.h) per pair on the matched 3D points with the match weights,
// in double precision on the CPU; `calibration` is the one the points were back-projected
// with. Result i: T ~ T_ts of pair i, with its inlier mask.
StatusOr<std::vector<RansacResult>> RansacPoses(const PairMatches& matches,
                                                const StereoCalibration& calibration,
                                                const RansacOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_MODELS_PAIR_PIPELINE_H_
