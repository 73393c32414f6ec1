// ToyRegression: a small real model behind DataParallelModel, for the distributed service's
// tests and benchmarks (registry name "toy-regression"). A tanh MLP regresses a fixed random
// teacher network over a synthetic dataset whose sample `id` is generated on demand from
// (data_seed, id) by a counter-based generator, so every rank sees the same data without
// files. The input is centred by a running mean kept as a buffer and updated from every
// micro-batch (as batch norm's statistics are), so the worker's rank-0 buffer broadcast
// matters to the result. Loss: mean squared error ("mse", trained); "mae" is reported.
// Optimiser: Adam at train.learning_rate with gradient-norm clipping at train.grad_clip_norm.
// With freeze_first_layer_epochs > 0 the first layer is frozen (requires_grad off) before
// that epoch, like a warm-up stage.
// Thread-safety: none (one training thread).
#ifndef NOCTUA_WORKER_TOY_REGRESSION_H_
#define NOCTUA_WORKER_TOY_REGRESSION_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/train/train_step.h"
#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

struct ToyRegressionOptions {
  int input_dim = 8;
  int hidden = 32;
  int layers = 2;         // hidden layers
  int outputs = 2;
  int64_t data_seed = 1;  // the dataset and the teacher
  double noise = 0.01;    // target noise (standard deviation)
  double momentum = 0.1;  // of the input running mean
  // The first layer trains only from this epoch on (a two-stage schedule, as the learning
  // pipeline's warm-up has; BeginEpoch switches it).
  int freeze_first_layer_epochs = 0;
  void VisitFields(FieldVisitor& v);
  Status Validate() const;
};

// Inputs [n, input_dim] and targets [n, outputs] (float32, CPU) of the given samples.
void ToyRegressionData(const ToyRegressionOptions& options, const std::vector<int64_t>& ids,
                       at::Tensor* inputs, at::Tensor* targets);

class ToyRegressionModel final : public DataParallelModel {
 public:
  // Parameters initialised from torch's generator seeded with `seed`.
  static StatusOr<std::unique_ptr<ToyRegressionModel>> Create(const ToyRegressionOptions& options,
                                                               double learning_rate,
                                                               double grad_clip_norm, int64_t seed,
                                                               const std::string& device);
  ~ToyRegressionModel() override;

  std::vector<at::Tensor> parameters() override;
  std::vector<at::Tensor> buffers() override;
  std::vector<std::string> LossNames() const override { return {"mae", "mse"}; }
  Status BeginEpoch(int64_t epoch) override;
  StatusOr<std::map<std::string, double>> ForwardBackward(const std::vector<int64_t>& sample_ids,
                                                          double loss_scale) override;
  Status OptimizerStep() override;
  void ZeroGrad() override;
  Status Save(const std::string& path, int64_t epoch, int64_t global_step) override;
  Status Load(const std::string& path, int64_t* epoch, int64_t* global_step) override;

 private:
  struct Impl;
  explicit ToyRegressionModel(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace noctua

#endif  // NOCTUA_WORKER_TOY_REGRESSION_H_
