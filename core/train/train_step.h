// DataParallelModel: what a data-parallel worker trains (docs/distributed.md). The worker
// owns the loop: it decides which sample ids each micro-batch holds, all-reduces the
// gradients between ForwardBackward and OptimizerStep, broadcasts buffers from rank 0 and
// tells the model when to save or load. The model owns everything else: data access,
// forward pass, losses, optimiser, gradient clipping, learning-rate schedule.
//
// Contract, relied on by the worker:
//   - parameters() and buffers() return the same tensors, in the same order, on every rank.
//     Which of them require grad may change only in BeginEpoch() (a new training stage):
//     the gradient buckets are laid out again after it. Gradients are read from and written
//     to parameters()[i].grad().
//   - ForwardBackward(ids, loss_scale) ADDS to every parameter's grad the gradient of
//     loss_scale * L(ids), where L is the mean training loss over the micro-batch `ids`. The
//     worker calls it for each micro-batch of a step with loss_scale = |ids| / |global
//     batch|, so after the all-reduce (a sum over ranks) the gradient is that of the mean
//     loss over the whole global batch, whatever the world size and the micro-batch split.
//     It returns the unscaled per-micro-batch means of the losses named by LossNames().
//   - OptimizerStep() applies the (already reduced) gradients: the same on every rank, so
//     parameters stay identical. ZeroGrad() clears them before a step.
//   - Save/Load write and read everything needed to continue bit-identically (parameters,
//     buffers, optimiser state, schedule position), atomically (core/inference/checkpoint.h).
// Errors are Status values; no exception escapes.
// Thread-safety: one thread drives a model; the worker may read gradients from autograd
// hooks on the thread that runs backward.
#ifndef NOCTUA_CORE_TRAIN_TRAIN_STEP_H_
#define NOCTUA_CORE_TRAIN_TRAIN_STEP_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/util/status.h"

namespace noctua {

class DataParallelModel {
 public:
  virtual ~DataParallelModel() = default;

  // Trainable parameters, in a fixed order on every rank.
  virtual std::vector<at::Tensor> parameters() = 0;
  // State that is not trained by gradients but must agree across ranks (batch-norm running
  // statistics): rank 0's values are broadcast before every step, as DDP does.
  virtual std::vector<at::Tensor> buffers() = 0;
  // Names of the values ForwardBackward returns, the same on every call and every rank.
  virtual std::vector<std::string> LossNames() const = 0;

  // Called before the first step of every epoch the worker trains (also when a round resumes
  // mid-epoch), on every rank: the place to switch training stages (e.g. the keypoint-only
  // warm-up of train.keypoint_only_epochs). The default does nothing.
  virtual Status BeginEpoch(int64_t epoch) { return Status::Ok(); }

  virtual StatusOr<std::map<std::string, double>> ForwardBackward(
      const std::vector<int64_t>& sample_ids, double loss_scale) = 0;
  // A hint: ForwardBackward will be called with `sample_ids` after the calls already hinted
  // (the training loop hints each micro-batch one ahead). A model that reads its data may
  // start reading them; a hint never changes what ForwardBackward computes. Default: ignored.
  virtual void Prefetch(const std::vector<int64_t>& sample_ids) {}
  virtual Status OptimizerStep() = 0;
  virtual void ZeroGrad() = 0;

  // `epoch` = the epoch the next step belongs to, `global_step` = optimiser steps taken.
  virtual Status Save(const std::string& path, int64_t epoch, int64_t global_step) = 0;
  virtual Status Load(const std::string& path, int64_t* epoch, int64_t* global_step) = 0;
};

}  // namespace noctua

#endif  // NOCTUA_CORE_TRAIN_TRAIN_STEP_H_
