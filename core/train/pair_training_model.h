// PairTrainingModel: one training stage of a learned method of Table 1 as a
// DataParallelModel: what `noctua train --local` and every noctua-worker rank train through
// the one training loop (training_loop.h), with StageTrainer's networks, losses and optimiser,
// on the pairs each step names.
//
// Sample ids are indices into the manifest's train split (0 .. train.size() - 1); a job's
// num_samples must not exceed it. Pairs are read with PairLoader::Read and the SGBM
// disparity cache of data.loader.disparity_cache, on one background thread for the
// micro-batches the loop hints (Prefetch; batch_prefetcher.h) where data.loader.read_ahead
// says so (by default on a GPU), else on demand. A two-stage method (transnet-after-featnet)
// trains one stage per job: stage 1 starts from the stage-0 job's checkpoint (init_checkpoint).
//
// Besides the stage's losses, "total" and "usable" (the share of the micro-batch's pairs with
// enough ground-truth inliers), every step reports "inliers" and "supervised" (per pair: the
// pose loss's and the keypoint loss's matches) and kHasGradientValue, with which the training
// loop (training_loop.h) skips the optimiser step of a global batch that taught nothing.
// Thread-safety: as DataParallelModel (one driving thread).
#ifndef NOCTUA_CORE_TRAIN_PAIR_TRAINING_MODEL_H_
#define NOCTUA_CORE_TRAIN_PAIR_TRAINING_MODEL_H_

#include <memory>
#include <string>

#include "core/config/config.h"
#include "core/inference/model_bundle.h"
#include "core/models/method_registry.h"
#include "core/train/train_step.h"
#include "core/train/training_loop.h"
#include "core/util/status.h"

namespace noctua {

struct PairTrainingModelOptions {
  std::string data_dir;            // a UTIAS-layout dataset
  std::string manifest;            // its manifest; empty: <data_dir>/manifest.txt
  std::string pretrained_featnet;  // a featnet checkpoint (transnet and colourspace rows)
  std::string init_checkpoint;     // start the networks from this checkpoint (e.g. stage 0)
  int stage = 0;                   // which stage of the method this job trains
  // The epoch this stage's training starts at: a cluster job's later stage continues the
  // job's epoch count, and its keypoint-only warm-up (train.keypoint_only_epochs) is the
  // stage's first epochs, as in `noctua train --local`, whose stages each count from 0.
  int64_t first_epoch = 0;
  std::string device = "cpu";
  int64_t seed = 0;                // network initialisation (the same on every rank)
  // Pairs at the end of the train split that are not trained on (the local harness's
  // validation pairs); sample ids cover the others.
  int64_t holdout_last = 0;
  std::string checkpoint_note = "noctua-worker";  // recorded in every checkpoint it saves
};

// The step values that describe the batch rather than a loss term, after the terms in
// LossNames(): the total loss, the share of usable pairs, the pose and keypoint losses'
// matches per pair, and whether the micro-batch produced a gradient.
inline constexpr const char* kPairStepStatistics[] = {"total", "usable", "inliers", "supervised",
                                                      kHasGradientValue};

// A DataParallelModel whose networks the caller can also read (to validate between steps).
class PairTrainingModel : public DataParallelModel {
 public:
  virtual ModelBundle& bundle() = 0;
  // Pairs the sample ids index: the train split less holdout_last.
  virtual int64_t num_samples() const = 0;
};

// Parses a JobSpec's model_options text: a JSON object with any of "manifest",
// "pretrained_featnet", "init_checkpoint", "stage" (unknown keys are INVALID_ARGUMENT).
Status ParsePairTrainingModelOptions(const std::string& json, PairTrainingModelOptions* options);

// INVALID_ARGUMENT for a method with nothing to train, a stage it lacks, a missing pretrained
// FeatNet, a later stage without the checkpoint it starts from (init_checkpoint, or for
// transnet-after-featnet's stage 1 the pretrained FeatNet that replaces stage 0); the data,
// manifest and checkpoint errors of their readers.
StatusOr<std::unique_ptr<PairTrainingModel>> CreatePairTrainingModel(
    Method method, const NoctuaConfig& config, const PairTrainingModelOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_PAIR_TRAINING_MODEL_H_
