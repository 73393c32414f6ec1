// CommGroup: the collectives a worker needs (sum all-reduce, broadcast), over a c10d
// ProcessGroup: Gloo for CPU tensors, NCCL for CUDA tensors. This file and its .cc are the
// only place that names the ProcessGroup classes, whose construction differs between
// libtorch 1.13 (Debian, CPU) and 2.x (CUDA builds); everything else sees CommGroup and
// c10d::Work. Both backends bootstrap from a c10d::Store (here the coordinator's, over RPC).
// Thread-safety: collectives must be issued in the same order on every rank; issue them from
// one thread at a time (the training thread, or autograd hooks it triggers).
#ifndef NOCTUA_WORKER_PROCESS_GROUP_H_
#define NOCTUA_WORKER_PROCESS_GROUP_H_

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <ATen/core/Tensor.h>
#include <torch/csrc/distributed/c10d/Store.hpp>
#include <torch/csrc/distributed/c10d/Work.hpp>

#include "core/util/status.h"

namespace noctua {

class CommGroup {
 public:
  virtual ~CommGroup() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  virtual std::string backend() const = 0;
  // Asynchronous in-place sum over ranks of one dense tensor.
  virtual c10::intrusive_ptr<c10d::Work> AllReduceSum(const at::Tensor& tensor) = 0;
  // Asynchronous in-place broadcast of `tensor` from rank `root`.
  virtual c10::intrusive_ptr<c10d::Work> Broadcast(const at::Tensor& tensor, int root) = 0;
};

struct CommGroupOptions {
  std::string backend = "gloo";  // "gloo" (CPU) or "nccl" (CUDA; needs NOCTUA_WITH_NCCL)
  std::string host = "127.0.0.1";  // Gloo: the address this rank's connections bind
  std::chrono::milliseconds timeout{60000};  // set-up and every collective
  int gloo_threads = 2;  // Gloo worker threads (collectives in flight at once)
};

// Builds the group; blocks until every rank has joined through `store` (or fails). Errors
// (a peer missing, the store's round closed) are UNAVAILABLE with the backend's message.
StatusOr<std::unique_ptr<CommGroup>> CreateCommGroup(const c10::intrusive_ptr<c10d::Store>& store,
                                                     int rank, int size,
                                                     const CommGroupOptions& options);

// Waits for `work`. Returns early with ABORTED when `abandon()` turns true (checked every
// ~50 ms), DEADLINE_EXCEEDED after `timeout`, UNAVAILABLE when the collective failed (a peer
// died: its connections closed). Safe to call on completed work.
Status WaitForWork(const c10::intrusive_ptr<c10d::Work>& work, const std::function<bool()>& abandon,
                   std::chrono::milliseconds timeout);

// Destroys groups in a background thread: a group whose collective is still in flight (a peer
// hung) can only be destroyed once its backend gives up, and the worker must not block on
// that. Join() waits for all of them (at exit).
class GroupReaper {
 public:
  ~GroupReaper() { Join(); }
  void Discard(std::unique_ptr<CommGroup> group);
  void Join();

 private:
  std::vector<std::thread> threads_;
};

}  // namespace noctua

#endif  // NOCTUA_WORKER_PROCESS_GROUP_H_
