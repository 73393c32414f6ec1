// GradReducer: sums the gradients of a model's parameters over the ranks of a CommGroup, in
// buckets of about `bucket_bytes` (DDP's layout: parameters in reverse order, since backward
// produces the last layers' gradients first; one dtype and device per bucket).
//
// With overlap on, autograd hooks on the parameters copy each gradient into its bucket as
// soon as backward produces it during the step's final micro-batch (ArmFinalBackward), and a
// full bucket's all-reduce starts while backward is still running. Buckets are launched
// strictly in index order, so every rank issues the same collectives in the same order
// whatever order its hooks fire in. Finish() fills and launches what is left (parameters
// that received no gradient count as zero), waits, and writes the sums into the parameters'
// grad. With overlap off, all buckets are filled and launched in Finish().
//
// The hook sees the micro-batch's gradient before autograd accumulates it, so the bucket gets
// grad-so-far + this gradient: the step's whole local gradient.
// Thread-safety: drive from the training thread; hooks run on the thread that runs backward.
#ifndef NOCTUA_WORKER_GRAD_REDUCER_H_
#define NOCTUA_WORKER_GRAD_REDUCER_H_

#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <utility>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/util/status.h"
#include "worker/process_group.h"

namespace noctua {

class GradReducer {
 public:
  // `group` must outlive the reducer. Parameters that do not require grad are skipped.
  GradReducer(std::vector<at::Tensor> params, CommGroup* group, int64_t bucket_bytes,
              bool overlap);
  ~GradReducer();
  GradReducer(const GradReducer&) = delete;
  GradReducer& operator=(const GradReducer&) = delete;

  // The next backward pass is the step's last: its gradients are final (overlap only).
  void ArmFinalBackward();
  // Completes the step's reduction; `abandon` and `timeout` as in WaitForWork.
  Status Finish(const std::function<bool()>& abandon, std::chrono::milliseconds timeout);

  int num_buckets() const { return static_cast<int>(buckets_.size()); }
  // Buckets whose all-reduce started inside backward during the last Finish()ed step.
  int launched_in_backward() const { return launched_in_backward_; }

 private:
  struct Slot {
    int param;
    int64_t offset, numel;
  };
  struct Bucket {
    at::Tensor flat;
    std::vector<Slot> slots;
    size_t ready = 0;
    c10::intrusive_ptr<c10d::Work> work;
  };

  void OnGrad(int param, const at::Tensor& grad);  // autograd hook
  void FillSlot(int param, const at::Tensor* grad);  // mu_ held
  void LaunchReadyInOrder();  // mu_ held

  std::vector<at::Tensor> params_;
  CommGroup* group_;
  bool overlap_;
  std::vector<std::pair<int, int>> where_;  // param -> (bucket, slot); (-1, -1) if skipped
  std::vector<bool> ready_;
  std::vector<Bucket> buckets_;
  std::vector<unsigned> hooks_;  // hook handle per param (when registered)
  std::mutex mu_;
  bool armed_ = false;
  size_t next_launch_ = 0;
  int launched_by_hooks_ = 0;
  int launched_in_backward_ = 0;
};

// Broadcasts `tensors` from rank 0 in place, packed into one flat tensor per dtype and device.
Status BroadcastFromRank0(const std::vector<at::Tensor>& tensors, CommGroup* group,
                          const std::function<bool()>& abandon, std::chrono::milliseconds timeout);

}  // namespace noctua

#endif  // NOCTUA_WORKER_GRAD_REDUCER_H_
