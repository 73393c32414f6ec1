// The local training harness (`noctua train --local`): trains any method of the registry on
// a dataset and manifest in one process, through every stage of the method, with a progress
// callback (epoch, step, loss terms, pairs/s, ETA), periodic validation on held-out pairs,
// periodic atomic checkpoints and resume.
//
// Files written to out_dir:
//   checkpoint-latest.ckpt       rewritten every checkpoint_every steps and at epoch ends
//   <method>.ckpt                the final model (what eval / localize / the localizer load)
//   train_log.jsonl              one JSON object per logged step and per validation, each with
//                                the stage's elapsed seconds
// Thread-safety: one call at a time per out_dir.
#ifndef NOCTUA_CORE_TRAIN_LOCAL_TRAINER_H_
#define NOCTUA_CORE_TRAIN_LOCAL_TRAINER_H_

#include <functional>
#include <map>
#include <string>

#include "core/config/config.h"
#include "core/geometry/path_errors.h"
#include "core/models/method_registry.h"
#include "core/util/status.h"

namespace noctua {

struct LocalTrainOptions {
  std::string data_dir;            // a UTIAS-layout dataset (real or rendered)
  std::string manifest;            // its manifest; training uses the train split
  std::string out_dir;             // checkpoints and the training log
  std::string resume;              // a checkpoint to continue from; "auto": out_dir's latest
  // Checkpoint of a trained featnet: required by transnet and the colourspace rows; for
  // transnet-after-featnet it replaces the first (FeatNet) stage, which is then skipped.
  std::string pretrained_featnet;
  std::string device = "cpu";
  int64_t max_steps = 0;           // per stage; 0: train.epochs full epochs
  // Per stage: the stage ends after the step that passes this many seconds (its final or
  // stage checkpoint is written as at a planned end); 0: no budget. Time-bounded runs (a GPU
  // lease) end with a usable model instead of being killed.
  double max_seconds = 0;
  int64_t checkpoint_every = 100;  // optimiser steps between checkpoints
  int64_t validate_every = 0;      // steps between validations; 0: at each epoch end only
  int validation_pairs = 16;       // held out from the end of the train split; 0: none
  double log_every_s = 5.0;        // progress callback period
};

struct TrainProgress {
  int stage = 0, num_stages = 1;
  int64_t epoch = 0, epochs = 0;
  int64_t step = 0;             // optimiser steps in this stage
  int64_t steps_total = 0;      // planned steps in this stage
  std::map<std::string, double> losses;  // mean of each term since the last report
  double total_loss = 0;
  double pairs_per_second = 0;
  double eta_seconds = 0;
  bool validation = false;      // this report is a validation result
  PathErrorSummary validation_summary;
};

using TrainProgressFn = std::function<void(const TrainProgress&)>;

// Returns the path of the final checkpoint. INVALID_ARGUMENT for a method with nothing to
// train, a missing pretrained FeatNet where the method needs one, or a resume checkpoint of
// another method or manifest.
StatusOr<std::string> TrainLocal(Method method, const NoctuaConfig& config,
                                 const LocalTrainOptions& options, const TrainProgressFn& progress);

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_LOCAL_TRAINER_H_
