#include "server/coordinator/coordinator.h"

namespace noctua {

StatusOr<std::unique_ptr<Coordinator>> Coordinator::Create(CoordinatorOptions options) {
  NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<JobStore> store, JobStore::Open(options.store));
  return std::unique_ptr<Coordinator>(new Coordinator(std::move(options), std::move(store)));
}

Coordinator::Coordinator(CoordinatorOptions options, std::unique_ptr<JobStore> store)
    : options_(std::move(options)),
      store_(std::move(store)),
      jobs_auth_(options_.token, "jobs"),
      workers_auth_(options_.worker_token.empty() ? options_.token : options_.worker_token,
                    "worker"),
      jobs_(store_.get(), &jobs_auth_),
      workers_(store_.get(), &workers_auth_) {
  jobs_auth_.RecogniseOtherRole(options_.worker_token, "worker");
  workers_auth_.RecogniseOtherRole(options_.token, "jobs");
}

Coordinator::~Coordinator() { Stop(); }

void Coordinator::Start() {
  monitor_ = std::thread([this] {
    const auto interval = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(options_.tick_interval_s));
    std::unique_lock<std::mutex> lock(mu_);
    while (!stop_) {
      lock.unlock();
      store_->Tick();
      lock.lock();
      cv_.wait_for(lock, interval, [this] { return stop_; });
    }
  });
}

void Coordinator::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (monitor_.joinable()) monitor_.join();
  store_->Shutdown();
}

}  // namespace noctua
