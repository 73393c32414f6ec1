// One training stage of one method: which parameters an Adam optimiser moves, the loss terms
// of the stage (style, content, dense SURF, keypoint, pose: docs/models.md, docs/surf.md and
// the paper's eq. total_loss), forward + backward on a batch, gradient clipping and the step.
//
// The split ForwardBackward / Step lets data-parallel workers all-reduce gradients between
// the two, and lets a worker accumulate several micro-batches into one update.
// Thread-safety: not synchronised; one thread drives a StageTrainer.
#ifndef NOCTUA_CORE_TRAIN_TRAINING_STEP_H_
#define NOCTUA_CORE_TRAIN_TRAINING_STEP_H_

#include <map>
#include <memory>
#include <string>

#include <torch/optim/adam.h>

#include "core/config/config.h"
#include "core/data/loader.h"
#include "core/inference/model_bundle.h"

namespace noctua {

struct StepLosses {
  std::map<std::string, double> terms;  // "style", "content", "surf", "keypoint", "pose"
  double total = 0;
  int64_t pairs = 0;         // pairs in the batch
  int64_t usable_pairs = 0;  // pairs with enough ground-truth inliers (feature losses)
  double mean_inliers = 0;     // ground-truth inliers per pair (the pose loss's matches)
  double mean_supervised = 0;  // matches per pair the keypoint loss counts
  bool has_gradient = false;  // false: nothing to learn from this batch (no usable pair)
};

// The calibration of a batch (PairBatch::calibration, N x 5): INVALID_ARGUMENT unless every
// row is the same valid camera.
StatusOr<StereoCalibration> BatchCalibration(const at::Tensor& calibration);

class StageTrainer {
 public:
  // `bundle` must outlive the trainer. Freezes what the stage does not train (requires_grad
  // off) and thaws what it does. INVALID_ARGUMENT for a stage index the method lacks.
  static StatusOr<std::unique_ptr<StageTrainer>> Create(ModelBundle* bundle, int stage,
                                                        const NoctuaConfig& config);

  // Losses of `batch` (CPU tensors, moved to the bundle's device here) and their backward
  // pass: the gradient of loss_scale * total is added to the parameters' gradients (a
  // data-parallel worker passes its micro-batch's share of the global batch). The returned
  // losses are unscaled. `pose_enabled` false: the keypoint-only warm-up.
  StatusOr<StepLosses> ForwardBackward(const PairBatch& batch, bool pose_enabled,
                                       double loss_scale = 1.0);
  // Scales the accumulated gradients (1 / micro-batches), clips their norm and steps Adam.
  // In the TransNet warm-up only TransNet moves: the other parameters' gradients are dropped
  // so that Adam's moments and step counts for them start with the stage's real losses.
  void Step(double gradient_scale = 1.0);
  void ZeroGrad();

  // True during the first train.transnet_warmup_steps steps of a stage that trains TransNet:
  // ForwardBackward then computes only the warm-up's L1 loss ("transnet_warmup": TransNet's
  // output against the target with the source's brightness and contrast). Counted by Adam's
  // steps on TransNet's parameters, so a resumed stage continues where it stopped.
  bool InTransNetWarmup() const;
  // Whether this stage has that warm-up at all (configured, and the stage trains TransNet).
  bool HasTransNetWarmup() const;

  int stage() const { return stage_; }
  const TrainingStage& stage_info() const { return info_; }
  torch::optim::Adam& optimizer() { return *optimizer_; }
  const std::vector<at::Tensor>& parameters() const { return params_; }

 private:
  StageTrainer(ModelBundle* bundle, int stage, const TrainingStage& info,
               const NoctuaConfig& config);
  StatusOr<StepLosses> WarmupForwardBackward(const PairBatch& batch, double loss_scale);

  ModelBundle* bundle_;
  int stage_;
  TrainingStage info_;
  NoctuaConfig config_;
  SE3 T_sv_;
  std::vector<at::Tensor> params_;
  std::unique_ptr<torch::optim::Adam> optimizer_;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_TRAINING_STEP_H_
