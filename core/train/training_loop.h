// The one training loop (docs/training.md, "The training loop"). `noctua train --local` and
// every noctua-worker rank drive a DataParallelModel through RunTrainingLoop; what differs
// between them sits behind three seams:
//
//   StepPlan        which sample ids each step of an epoch trains on this rank, split into
//                   micro-batches (the seeded schedule of sharding.h; a worker's coordinator
//                   assignments)
//   Collective      what the ranks exchange: nothing in one process; in a worker, the
//                   gradient all-reduce, the step values' sum and rank 0's buffers
//   CheckpointSink  where checkpoints go: local files, or a commit to the coordinator
//
// One step: ZeroGrad; ForwardBackward for each micro-batch with loss_scale |micro| / |global
// batch|, each micro-batch hinted to the model (Prefetch) one ahead, across steps of an epoch (Collective::BeforeFinalBackward before the last, so that gradient buckets can be
// reduced during it); ReduceGradients; ReduceValues (each step value weighted by its
// micro-batch's share, summed over ranks: the global batch's means); OptimizerStep, unless the
// model reports a "has_gradient" value and it is 0 for the whole global batch (no pair had
// enough ground-truth inliers and no warm-up loss ran: every rank sees the same reduced value
// and skips alike, and Adam's moments are not decayed by an empty step); SyncBuffers. The step
// counts either way. Then the observer sees the step; at an epoch end, every
// checkpoint_every steps, at the last step and when the time budget is spent, the sink saves.
// Thread-safety: one thread runs a loop; `interrupted` may read flags set by other threads.
#ifndef NOCTUA_CORE_TRAIN_TRAINING_LOOP_H_
#define NOCTUA_CORE_TRAIN_TRAINING_LOOP_H_

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/train/sharding.h"
#include "core/train/train_step.h"
#include "core/util/status.h"

namespace noctua {

// The name of the step value that says whether a micro-batch produced a gradient (1 or 0).
inline constexpr char kHasGradientValue[] = "has_gradient";

struct PlannedStep {
  int64_t step_in_epoch = 0;  // 0 .. steps_per_epoch - 1
  int64_t global_count = 0;   // pairs in the global batch, over every rank
  // This rank's micro-batches, in order; none when the global batch has no pair for this rank
  // (the rank still takes part in the step's collectives).
  std::vector<std::vector<int64_t>> micro_batches;
};

class StepPlan {
 public:
  virtual ~StepPlan() = default;
  // The steps this rank trains in `epoch`, in order, starting at step_in_epoch `first` (a
  // resumed epoch skips what it already trained).
  virtual StatusOr<std::vector<PlannedStep>> Epoch(int64_t epoch, int64_t first) = 0;
};

// The seeded schedule of sharding.h for one rank: what the coordinator assigns that rank
// when no member fails. micro_batch_size 0: one micro-batch per step.
class ScheduleStepPlan final : public StepPlan {
 public:
  ScheduleStepPlan(TrainSchedule schedule, int64_t seed, int world_size, int rank,
                   int64_t micro_batch_size);
  StatusOr<std::vector<PlannedStep>> Epoch(int64_t epoch, int64_t first) override;

 private:
  TrainSchedule schedule_;
  int64_t seed_;
  int world_size_, rank_;
  int64_t micro_;
};

// Splits one rank's ids of a step into micro-batches of at most `micro_batch_size` (0: one).
std::vector<std::vector<int64_t>> SplitMicroBatches(const std::vector<int64_t>& ids,
                                                    int64_t micro_batch_size);

// The default does what one process needs: nothing.
class Collective {
 public:
  virtual ~Collective() = default;
  // Before the first step: make every rank's parameters and buffers rank 0's.
  virtual Status Begin(const std::vector<at::Tensor>& parameters,
                       const std::vector<at::Tensor>& buffers) {
    return Status::Ok();
  }
  // At every epoch start, after DataParallelModel::BeginEpoch (a new stage may train other
  // parameters).
  virtual Status BeginEpoch(const std::vector<at::Tensor>& parameters) { return Status::Ok(); }
  // The next backward pass is the step's last on this rank.
  virtual void BeforeFinalBackward() {}
  // Sums every parameter's gradient over the ranks (in place).
  virtual Status ReduceGradients() { return Status::Ok(); }
  // Sums `values` over the ranks (in place, the same order on every rank).
  virtual Status ReduceValues(std::vector<double>* values) { return Status::Ok(); }
  // Makes every rank's buffers rank 0's.
  virtual Status SyncBuffers(const std::vector<at::Tensor>& buffers) { return Status::Ok(); }
};

// Where a checkpoint stands: `global_step` optimiser steps taken, the next step being step
// `step_in_epoch` of `epoch`.
struct CheckpointPoint {
  int64_t epoch = 0;
  int64_t step_in_epoch = 0;
  int64_t global_step = 0;
};

class CheckpointSink {
 public:
  virtual ~CheckpointSink() = default;
  // Saves `model`. `final`: the loop ends after this (its last step, or the time budget).
  // Returns true when training must stop here (a coordinator ending the round).
  virtual StatusOr<bool> Save(DataParallelModel& model, const CheckpointPoint& at,
                              bool final) = 0;
};

// What the observer sees after every step.
struct StepRecord {
  int64_t epoch = 0;
  int64_t step_in_epoch = 0;  // steps done in the epoch, this one included
  int64_t global_step = 0;    // optimiser steps done, this one included
  int64_t pairs = 0;          // the global batch
  std::map<std::string, double> values;  // the global batch's means, by LossNames()
  bool stepped = false;       // the optimiser stepped (false: no gradient anywhere)
  bool epoch_end = false;
  double seconds = 0;         // since the loop started
  double step_seconds = 0;
};

struct TrainingLoopOptions {
  int64_t epochs = 1;
  int64_t steps_per_epoch = 0;
  // The loop ends after this many global steps; 0: epochs * steps_per_epoch.
  int64_t stop_after = 0;
  // Where the model's state stands (a restored checkpoint's point; zeros for a fresh start).
  int64_t start_epoch = 0;
  int64_t start_global_step = 0;
  int64_t checkpoint_every = 0;  // global steps between checkpoints besides epoch ends; 0: none
  double max_seconds = 0;        // stop (with a final checkpoint) after this long; 0: no budget
  std::function<bool()> interrupted;  // checked before every step; true: stop without saving
  // Called before each micro-batch's forward pass (an audit log of sample ids); the global
  // step it names is the one being taken.
  std::function<void(int64_t epoch, const PlannedStep& step, int64_t global_step, int micro)>
      on_micro_batch;
  std::function<Status(const StepRecord&)> on_step;  // an error stops the loop
};

struct TrainingLoopResult {
  enum class End {
    kFinished,     // stop_after steps done (the final checkpoint saved)
    kOutOfTime,    // max_seconds spent (the final checkpoint saved)
    kInterrupted,  // `interrupted` said so
    kSinkStopped,  // the sink asked to stop (its checkpoint saved)
    kFailed,       // `status` says why; `failed_in` where
  };
  enum class Part { kNone, kModel, kPlan, kCollective, kSink, kObserver };
  End end = End::kFailed;
  Part failed_in = Part::kNone;
  Status status;
  int64_t epoch = 0;        // where the loop stopped
  int64_t global_step = 0;
};

TrainingLoopResult RunTrainingLoop(DataParallelModel& model, StepPlan& plan,
                                   Collective& collective, CheckpointSink& sink,
                                   const TrainingLoopOptions& options);

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_TRAINING_LOOP_H_
