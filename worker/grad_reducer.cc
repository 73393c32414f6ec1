#include "worker/grad_reducer.h"

#include <map>
#include <tuple>

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>

namespace noctua {

GradReducer::GradReducer(std::vector<at::Tensor> params, CommGroup* group, int64_t bucket_bytes,
                         bool overlap)
    : params_(std::move(params)), group_(group), overlap_(overlap) {
  where_.assign(params_.size(), {-1, -1});
  ready_.assign(params_.size(), false);
  // Reverse order: roughly the order in which backward produces the gradients.
  int64_t bytes = 0;
  for (int i = static_cast<int>(params_.size()) - 1; i >= 0; --i) {
    const at::Tensor& p = params_[i];
    if (!p.requires_grad()) continue;
    const int64_t pbytes = p.numel() * static_cast<int64_t>(p.element_size());
    bool fresh = buckets_.empty() || bytes + pbytes > bucket_bytes;
    if (!fresh) {
      const at::Tensor& first = params_[buckets_.back().slots.front().param];
      fresh = first.scalar_type() != p.scalar_type() || first.device() != p.device();
    }
    if (fresh) {
      buckets_.emplace_back();
      bytes = 0;
    }
    Bucket& b = buckets_.back();
    const int64_t offset = b.slots.empty() ? 0 : b.slots.back().offset + b.slots.back().numel;
    where_[i] = {static_cast<int>(buckets_.size()) - 1, static_cast<int>(b.slots.size())};
    b.slots.push_back(Slot{i, offset, p.numel()});
    bytes += pbytes;
  }
  for (Bucket& b : buckets_) {
    const at::Tensor& first = params_[b.slots.front().param];
    b.flat = at::zeros({b.slots.back().offset + b.slots.back().numel}, first.options());
  }
  if (overlap_) {
    hooks_.assign(params_.size(), 0);
    for (size_t i = 0; i < params_.size(); ++i) {
      if (where_[i].first < 0) continue;
      const int idx = static_cast<int>(i);
      hooks_[i] = params_[i].register_hook([this, idx](const at::Tensor& grad) { OnGrad(idx, grad); });
    }
  }
}

GradReducer::~GradReducer() {
  if (!overlap_) return;
  for (size_t i = 0; i < params_.size(); ++i) {
    if (where_[i].first >= 0) params_[i].remove_hook(hooks_[i]);
  }
}

void GradReducer::ArmFinalBackward() {
  std::lock_guard<std::mutex> lock(mu_);
  armed_ = overlap_;
}

void GradReducer::FillSlot(int param, const at::Tensor* grad) {
  const auto [b, s] = where_[param];
  Bucket& bucket = buckets_[b];
  const Slot& slot = bucket.slots[s];
  at::Tensor view = bucket.flat.narrow(0, slot.offset, slot.numel);
  const at::Tensor& acc = params_[param].grad();
  if (grad && acc.defined()) {
    at::add_out(view, acc.reshape({-1}), grad->reshape({-1}));
  } else if (grad) {
    view.copy_(grad->reshape({-1}));
  } else if (acc.defined()) {
    view.copy_(acc.reshape({-1}));
  } else {
    view.zero_();
  }
  ready_[param] = true;
  ++bucket.ready;
}

void GradReducer::OnGrad(int param, const at::Tensor& grad) {
  std::lock_guard<std::mutex> lock(mu_);
  if (!armed_ || ready_[param]) return;
  at::NoGradGuard no_grad;
  FillSlot(param, &grad);
  LaunchReadyInOrder();
}

void GradReducer::LaunchReadyInOrder() {
  while (next_launch_ < buckets_.size() &&
         buckets_[next_launch_].ready == buckets_[next_launch_].slots.size()) {
    Bucket& b = buckets_[next_launch_];
    b.work = group_->AllReduceSum(b.flat);
    if (armed_) ++launched_by_hooks_;
    ++next_launch_;
  }
}

Status GradReducer::Finish(const std::function<bool()>& abandon, std::chrono::milliseconds timeout) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    at::NoGradGuard no_grad;
    armed_ = false;
    launched_in_backward_ = launched_by_hooks_;
    launched_by_hooks_ = 0;
    for (size_t b = next_launch_; b < buckets_.size(); ++b) {
      for (const Slot& s : buckets_[b].slots) {
        if (!ready_[s.param]) FillSlot(s.param, nullptr);
      }
    }
    LaunchReadyInOrder();
  }
  Status status;
  for (Bucket& b : buckets_) {
    if (status.ok()) status = WaitForWork(b.work, abandon, timeout);
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (status.ok()) {
    at::NoGradGuard no_grad;
    for (const Bucket& b : buckets_) {
      for (const Slot& s : b.slots) {
        at::Tensor& p = params_[s.param];
        at::Tensor sum = b.flat.narrow(0, s.offset, s.numel).view(p.sizes());
        if (!p.grad().defined()) {
          p.mutable_grad() = sum.clone();
        } else {
          p.mutable_grad().copy_(sum);
        }
      }
    }
  }
  for (Bucket& b : buckets_) {
    b.ready = 0;
    b.work.reset();
  }
  std::fill(ready_.begin(), ready_.end(), false);
  next_launch_ = 0;
  return status;
}

Status BroadcastFromRank0(const std::vector<at::Tensor>& tensors, CommGroup* group,
                          const std::function<bool()>& abandon, std::chrono::milliseconds timeout) {
  if (tensors.empty()) return Status::Ok();
  at::NoGradGuard no_grad;
  // Group by (dtype, device), keeping the order within a group.
  std::map<std::pair<int, std::string>, std::vector<at::Tensor>> groups;
  for (const at::Tensor& t : tensors) {
    groups[{static_cast<int>(t.scalar_type()), t.device().str()}].push_back(t);
  }
  for (auto& [key, ts] : groups) {
    std::vector<at::Tensor> flat_parts;
    for (const at::Tensor& t : ts) flat_parts.push_back(t.detach().reshape({-1}));
    at::Tensor flat = at::cat(flat_parts);
    NOCTUA_RETURN_IF_ERROR(WaitForWork(group->Broadcast(flat, 0), abandon, timeout));
    if (group->rank() != 0) {
      int64_t offset = 0;
      for (const at::Tensor& t : ts) {
        at::Tensor dst = t;
        dst.detach().copy_(flat.narrow(0, offset, t.numel()).view(t.sizes()));
        offset += t.numel();
      }
    }
  }
  return Status::Ok();
}

}  // namespace noctua
