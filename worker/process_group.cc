#include "worker/process_group.h"

#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

#include <fmt/format.h>
#ifdef NOCTUA_WITH_GLOO
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#endif
#ifdef NOCTUA_WITH_NCCL
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif

namespace noctua {
namespace {

// c10::Error messages carry a backtrace after the first line; logs want the first line.
std::string FirstLine(const char* what) {
  std::string s(what);
  const auto nl = s.find('\n');
  return nl == std::string::npos ? s : s.substr(0, nl);
}

// PG is a c10d backend class with allreduce/broadcast over std::vector<at::Tensor>&: in
// libtorch 1.13 a ProcessGroup, in 2.x a Backend; the calls are the same.
template <typename PG>
class C10dGroup final : public CommGroup {
 public:
  C10dGroup(c10::intrusive_ptr<PG> pg, int rank, int size, std::string backend)
      : pg_(std::move(pg)), rank_(rank), size_(size), backend_(std::move(backend)) {}
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  std::string backend() const override { return backend_; }
  c10::intrusive_ptr<c10d::Work> AllReduceSum(const at::Tensor& tensor) override {
    std::vector<at::Tensor> tensors{tensor};
    c10d::AllreduceOptions opts;
    opts.reduceOp = c10d::ReduceOp::SUM;
    return pg_->allreduce(tensors, opts);
  }
  c10::intrusive_ptr<c10d::Work> Broadcast(const at::Tensor& tensor, int root) override {
    std::vector<at::Tensor> tensors{tensor};
    c10d::BroadcastOptions opts;
    opts.rootRank = root;
    opts.rootTensor = 0;
    return pg_->broadcast(tensors, opts);
  }

 private:
  c10::intrusive_ptr<PG> pg_;
  int rank_, size_;
  std::string backend_;
};

}  // namespace

StatusOr<std::unique_ptr<CommGroup>> CreateCommGroup(const c10::intrusive_ptr<c10d::Store>& store,
                                                     int rank, int size,
                                                     const CommGroupOptions& options) {
  try {
    if (options.backend == "gloo") {
#ifdef NOCTUA_WITH_GLOO
      auto opts = c10d::ProcessGroupGloo::Options::create(options.timeout);
      opts->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname(options.host));
      opts->threads = options.gloo_threads;
      auto pg = c10::make_intrusive<c10d::ProcessGroupGloo>(store, rank, size, opts);
      return std::unique_ptr<CommGroup>(
          new C10dGroup<c10d::ProcessGroupGloo>(std::move(pg), rank, size, "gloo"));
#else
      return UnimplementedError("backend gloo: this worker was built without Gloo "
                                "(NOCTUA_WITH_GLOO=OFF); use a CUDA device (NCCL)");
#endif
    }
    if (options.backend == "nccl") {
#ifdef NOCTUA_WITH_NCCL
      auto opts = c10d::ProcessGroupNCCL::Options::create();
      opts->timeout = options.timeout;
      auto pg = c10::make_intrusive<c10d::ProcessGroupNCCL>(store, rank, size, opts);
      return std::unique_ptr<CommGroup>(
          new C10dGroup<c10d::ProcessGroupNCCL>(std::move(pg), rank, size, "nccl"));
#else
      return UnimplementedError("backend nccl: this worker was built without NCCL");
#endif
    }
    return InvalidArgumentError("unknown collective backend '" + options.backend + "'");
  } catch (const std::exception& e) {
    return UnavailableError(fmt::format("{} group set-up (rank {} of {}) failed: {}",
                                        options.backend, rank, size, FirstLine(e.what())));
  }
}

Status WaitForWork(const c10::intrusive_ptr<c10d::Work>& work, const std::function<bool()>& abandon,
                   std::chrono::milliseconds timeout) {
  struct Waiter {
    std::mutex mu;
    std::condition_variable cv;
    bool done = false;
  };
  auto waiter = std::make_shared<Waiter>();
  try {
    // The future completes when the collective does (successfully or not); waiting on our
    // own condition variable lets us look at `abandon` while it runs.
    work->getFuture()->addCallback([waiter](c10::ivalue::Future&) {
      std::lock_guard<std::mutex> lock(waiter->mu);
      waiter->done = true;
      waiter->cv.notify_all();
    });
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    {
      std::unique_lock<std::mutex> lock(waiter->mu);
      while (!waiter->done) {
        if (abandon && abandon()) return AbortedError("collective abandoned: the round ended");
        if (std::chrono::steady_clock::now() >= deadline) {
          return DeadlineExceededError(
              fmt::format("collective did not finish within {} ms", timeout.count()));
        }
        waiter->cv.wait_for(lock, std::chrono::milliseconds(50));
      }
    }
    work->wait();  // rethrows the backend's error, if any
    return Status::Ok();
  } catch (const std::exception& e) {
    return UnavailableError(fmt::format("collective failed: {}", FirstLine(e.what())));
  }
}

void GroupReaper::Discard(std::unique_ptr<CommGroup> group) {
  if (!group) return;
  threads_.emplace_back([g = std::move(group)]() mutable { g.reset(); });
}

void GroupReaper::Join() {
  for (std::thread& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
}

}  // namespace noctua
