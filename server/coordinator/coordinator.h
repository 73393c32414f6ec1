// The coordinator assembled: the JobStore, its two gRPC services and the monitor thread that
// enforces heartbeat deadlines and rendezvous timing. noctua-coordinator serves it through
// the ServerShell; tests and benchmarks serve it in-process.
// Thread-safety: Start/Stop from one thread; the services are called by gRPC's threads.
#ifndef NOCTUA_SERVER_COORDINATOR_COORDINATOR_H_
#define NOCTUA_SERVER_COORDINATOR_COORDINATOR_H_

#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "server/coordinator/job_store.h"
#include "rpc/token.h"
#include "server/coordinator/services.h"

namespace noctua {

struct CoordinatorOptions {
  JobStoreOptions store;
  // Credentials by role (rpc/token.h): `token` opens noctua.v1.Jobs, `worker_token`
  // noctua.v1.Workers; an empty worker_token means `token` opens both. Both empty: no
  // authentication (tests of the unauthenticated path).
  std::string token;
  std::string worker_token;
  double tick_interval_s = 0.05;  // how often deadlines are checked
};

class Coordinator {
 public:
  static StatusOr<std::unique_ptr<Coordinator>> Create(CoordinatorOptions options);
  ~Coordinator();

  // The services to register on a server; owned by this object.
  std::vector<grpc::Service*> services() { return {&jobs_, &workers_}; }
  JobStore* store() { return store_.get(); }

  // Starts the monitor thread.
  void Start();
  // Wakes every blocked call and stops the monitor; call before shutting the server down.
  void Stop();

 private:
  Coordinator(CoordinatorOptions options, std::unique_ptr<JobStore> store);

  const CoordinatorOptions options_;
  std::unique_ptr<JobStore> store_;
  TokenChecker jobs_auth_;
  TokenChecker workers_auth_;
  JobsService jobs_;
  WorkersService workers_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread monitor_;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_COORDINATOR_COORDINATOR_H_
