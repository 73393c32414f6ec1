#include "worker/training_seams.h"

#include <utility>

#include <ATen/ATen.h>
#include <fmt/format.h>

namespace noctua {

AssignmentStepPlan::AssignmentStepPlan(CoordinatorClient* client, v1::WorkerScope scope,
                                       int64_t micro_batch_size, std::function<bool()> abandon)
    : client_(client), scope_(std::move(scope)), micro_(micro_batch_size),
      abandon_(std::move(abandon)) {}

StatusOr<std::vector<PlannedStep>> AssignmentStepPlan::Epoch(int64_t epoch, int64_t first) {
  v1::GetAssignmentRequest req;
  *req.mutable_scope() = scope_;
  req.set_epoch(epoch);
  NOCTUA_ASSIGN_OR_RETURN(v1::Assignment assignment, client_->GetAssignment(req, abandon_));
  std::vector<PlannedStep> steps;
  steps.reserve(static_cast<size_t>(assignment.steps_size()));
  for (const v1::StepShard& shard : assignment.steps()) {
    // The coordinator knows what the round restored from; a step before `first` would train
    // a batch twice.
    if (shard.step() < first) {
      return InternalError(fmt::format("assignment for epoch {} starts at step {}, the model at {}",
                                       epoch, shard.step(), first));
    }
    PlannedStep step;
    step.step_in_epoch = shard.step();
    step.global_count = shard.global_count();
    step.micro_batches = SplitMicroBatches(
        std::vector<int64_t>(shard.sample_ids().begin(), shard.sample_ids().end()), micro_);
    steps.push_back(std::move(step));
  }
  return steps;
}

GroupCollective::GroupCollective(CommGroup* group, at::Device device, int64_t bucket_bytes,
                                 bool overlap, std::function<bool()> abandon,
                                 std::chrono::milliseconds timeout)
    : group_(group), device_(device), bucket_bytes_(bucket_bytes), overlap_(overlap),
      abandon_(std::move(abandon)), timeout_(timeout) {}

Status GroupCollective::Begin(const std::vector<at::Tensor>& parameters,
                              const std::vector<at::Tensor>& buffers) {
  std::vector<at::Tensor> all = parameters;
  all.insert(all.end(), buffers.begin(), buffers.end());
  return BroadcastFromRank0(all, group_, abandon_, timeout_);
}

Status GroupCollective::BeginEpoch(const std::vector<at::Tensor>& parameters) {
  reducer_.reset();  // its hooks go before the new reducer's are registered
  reducer_ = std::make_unique<GradReducer>(parameters, group_, bucket_bytes_, overlap_);
  return Status::Ok();
}

void GroupCollective::BeforeFinalBackward() {
  if (reducer_) reducer_->ArmFinalBackward();
}

Status GroupCollective::ReduceGradients() {
  if (!reducer_) return FailedPreconditionError("ReduceGradients before BeginEpoch");
  return reducer_->Finish(abandon_, timeout_);
}

Status GroupCollective::ReduceValues(std::vector<double>* values) {
  at::Tensor sum = at::tensor(*values, at::TensorOptions().dtype(at::kDouble)).to(device_);
  NOCTUA_RETURN_IF_ERROR(WaitForWork(group_->AllReduceSum(sum), abandon_, timeout_));
  const at::Tensor host = sum.cpu().contiguous();
  const double* p = host.data_ptr<double>();
  values->assign(p, p + host.numel());
  return Status::Ok();
}

Status GroupCollective::SyncBuffers(const std::vector<at::Tensor>& buffers) {
  return BroadcastFromRank0(buffers, group_, abandon_, timeout_);
}

}  // namespace noctua
