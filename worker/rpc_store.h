// RpcStore: a c10d::Store whose keys live on the coordinator (the Workers service's Store*
// calls), scoped by job and round there. ProcessGroupGloo and ProcessGroupNCCL bootstrap
// from it exactly as from a TCPStore. Waits are long polls of at most a second each, so a
// round that ends (the coordinator closes its scope: ABORTED) or an `abandon` check that
// turns true stops a blocked group set-up promptly. Errors are thrown as std::runtime_error,
// as c10d expects of a Store.
// Thread-safety: c10d may call it from several threads; each call is independent.
#ifndef NOCTUA_WORKER_RPC_STORE_H_
#define NOCTUA_WORKER_RPC_STORE_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <torch/csrc/distributed/c10d/Store.hpp>

#include "noctua/v1/workers.pb.h"
#include "worker/coordinator_client.h"

namespace noctua {

class RpcStore : public c10d::Store {
 public:
  // `client` must outlive the store.
  RpcStore(CoordinatorClient* client, v1::WorkerScope scope, std::chrono::milliseconds timeout,
           std::function<bool()> abandon);

  void set(const std::string& key, const std::vector<uint8_t>& value) override;
  std::vector<uint8_t> compareSet(const std::string& key, const std::vector<uint8_t>& expected,
                                  const std::vector<uint8_t>& desired) override;
  std::vector<uint8_t> get(const std::string& key) override;
  int64_t add(const std::string& key, int64_t value) override;
  bool deleteKey(const std::string& key) override;
  bool check(const std::vector<std::string>& keys) override;
  int64_t getNumKeys() override;
  void wait(const std::vector<std::string>& keys) override;
  void wait(const std::vector<std::string>& keys, const std::chrono::milliseconds& timeout) override;
  // libtorch 2.x declares clone() pure virtual; 1.13 has no such member (hence no override).
  c10::intrusive_ptr<c10d::Store> clone();

 private:
  [[noreturn]] void Fail(const std::string& op, const Status& status) const;
  // Throws when the wait should stop (abandoned, past the deadline).
  void CheckContinue(const std::string& op, std::chrono::steady_clock::time_point deadline) const;

  CoordinatorClient* client_;
  v1::WorkerScope scope_;
  std::function<bool()> abandon_;
};

}  // namespace noctua

#endif  // NOCTUA_WORKER_RPC_STORE_H_
