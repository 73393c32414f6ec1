// The worker's side of the training loop's seams (core/train/training_loop.h): the
// coordinator's assignments as a StepPlan, and a CommGroup as the Collective (gradient
// buckets all-reduced during the last backward, the step values summed, rank 0's parameters
// and buffers broadcast). Every collective waits with the round's abandon check and timeout.
// Thread-safety: one training thread; the reducer's autograd hooks run on backward's thread.
#ifndef NOCTUA_WORKER_TRAINING_SEAMS_H_
#define NOCTUA_WORKER_TRAINING_SEAMS_H_

#include <chrono>
#include <functional>
#include <memory>
#include <vector>

#include "core/train/training_loop.h"
#include "worker/coordinator_client.h"
#include "worker/grad_reducer.h"
#include "worker/process_group.h"

namespace noctua {

// Asks the coordinator for this rank's part of each epoch (GetAssignment): the steps not yet
// trained, each split into micro-batches of micro_batch_size (0: one).
class AssignmentStepPlan final : public StepPlan {
 public:
  // `client` must outlive the plan.
  AssignmentStepPlan(CoordinatorClient* client, v1::WorkerScope scope, int64_t micro_batch_size,
                     std::function<bool()> abandon);
  StatusOr<std::vector<PlannedStep>> Epoch(int64_t epoch, int64_t first) override;

 private:
  CoordinatorClient* client_;
  v1::WorkerScope scope_;
  int64_t micro_;
  std::function<bool()> abandon_;
};

class GroupCollective final : public Collective {
 public:
  // `group` must outlive the collective. `device`: where the step values are summed (NCCL
  // reduces device tensors only).
  GroupCollective(CommGroup* group, at::Device device, int64_t bucket_bytes, bool overlap,
                  std::function<bool()> abandon, std::chrono::milliseconds timeout);

  Status Begin(const std::vector<at::Tensor>& parameters,
               const std::vector<at::Tensor>& buffers) override;
  // Lays the gradient buckets out again: a new stage may train other parameters.
  Status BeginEpoch(const std::vector<at::Tensor>& parameters) override;
  void BeforeFinalBackward() override;
  Status ReduceGradients() override;
  Status ReduceValues(std::vector<double>* values) override;
  Status SyncBuffers(const std::vector<at::Tensor>& buffers) override;

 private:
  CommGroup* group_;
  at::Device device_;
  int64_t bucket_bytes_;
  bool overlap_;
  std::function<bool()> abandon_;
  std::chrono::milliseconds timeout_;
  std::unique_ptr<GradReducer> reducer_;
};

}  // namespace noctua

#endif  // NOCTUA_WORKER_TRAINING_SEAMS_H_
