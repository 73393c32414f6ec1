// The "train" config section: loss weights, optimiser and schedule. Defaults are the
// paper's values (what-to-learn.tex, Training and Inference) and, where the paper is silent,
// the public FeatNet code's (docs/training.md, What a training step does; docs/models.md,
// Stereo, pose and losses).
#ifndef NOCTUA_CORE_TRAIN_TRAIN_OPTIONS_H_
#define NOCTUA_CORE_TRAIN_TRAIN_OPTIONS_H_

#include <cstdint>
#include <string>

#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

struct LossWeights {
  double style = 1e-5;     // lambda_1
  double content = 1e-5;   // lambda_2
  double pose = 10.0;      // lambda_3
  double keypoint = 2.0;   // lambda_4
  double rotation = 10.0;  // lambda inside the pose loss, on |C C_hat^T - 1|^2
  double surf = 1.0;       // transnet-surf: the dense SURF L1 term (Porav et al.; no paper value)
  // The matching loss (-log p of the true correspondence; pair_pipeline.h): not in the paper;
  // 0 trains with the paper's losses only. Counted wherever the keypoint loss is.
  double match = 0.0;
  void VisitFields(FieldVisitor& v);
};

struct TrainOptions {
  LossWeights weights;
  double learning_rate = 1e-5;    // Adam; the public FeatNet-only setting is 1e-4
  int epochs = 100;
  int batch_size = 2;             // pairs per optimiser step (global, across workers)
  double grad_clip_norm = 2.0;    // 0 disables clipping
  int keypoint_only_epochs = 0;   // public warm-up: pose loss switched on after these
  // A stage that trains TransNet first spends this many optimiser steps teaching it to pass
  // the target image through with its source's brightness and contrast (an L1 loss; see
  // StageTrainer), so that the rest of the stage starts where raw images would put FeatNet,
  // not behind a random TransNet's garbled picture. Not in the paper; 0: its random start.
  // On four CPU pairs the joint model localized 4 of 4 after 200 + 20 steps, against 1 of 4
  // after 20 and 3 of 4 after 60 from the random start (docs/training.md, "Learning").
  int transnet_warmup_steps = 200;
  // Training outlier rejection, in models.outlier_check's unit (stereo, the default: pixels).
  double outlier_tolerance = 3.0;
  int min_inliers = 6;            // fewer ground-truth inliers: the pair is skipped
  // models.keypoint_supervision "visible": a true correspondence counts as unoccluded where
  // the target's disparity there is within this many pixels of the true point's.
  double visibility_tolerance = 1.0;
  // tau of the soft matcher. The public code's 100 (1 / 0.01) suits ImageNet descriptors; with
  // Noctua's (models.descriptor_norm "image", trained from scratch) the true match's ZNCC
  // trails the best by ~0.15 at first, e^-15 of the mass at 100: its gradient vanishes and
  // training crawls. 30 learns about twice as fast (docs/training.md, "Learning").
  double match_temperature = 30.0;
  // "float32", or "bf16": bf16 autocast for the networks' convolutions on CUDA (heads,
  // matching, geometry, SVD and loss reductions stay float32; core/models/autocast.h).
  std::string precision = "float32";
  int64_t seed = 0;

  Status Validate() const;
  void VisitFields(FieldVisitor& v);
};

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_TRAIN_OPTIONS_H_
