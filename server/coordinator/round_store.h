// The key-value store behind the Store* RPCs: what c10d's ProcessGroupGloo and
// ProcessGroupNCCL exchange to bootstrap (addresses, NCCL unique ids, counters). Keys live in
// scopes named by job and round ("job/<id>/round/<r>/"); a scope opens when its round
// starts and closes when the round ends, which wakes every waiter with ABORTED, so members
// of a failed round stop their group set-up at once instead of timing out.
// Thread-safety: all methods may be called concurrently.
#ifndef NOCTUA_SERVER_COORDINATOR_ROUND_STORE_H_
#define NOCTUA_SERVER_COORDINATOR_ROUND_STORE_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/util/status.h"

namespace noctua {

class RoundStore {
 public:
  // Called repeatedly while waiting; returning true ends the wait with CANCELLED (the
  // client went away or the server is stopping).
  using CancelCheck = std::function<bool()>;

  void OpenScope(const std::string& scope);
  // Drops the scope's keys and wakes its waiters (ABORTED). Unknown scopes are ignored.
  void CloseScope(const std::string& scope);
  // Closes every scope (server shutdown).
  void CloseAll();

  // Every call: ABORTED when the scope is not open.
  Status Set(const std::string& scope, const std::string& key, std::string value);
  // The value, or nullopt when the key is still absent after `wait`.
  StatusOr<std::optional<std::string>> Get(const std::string& scope, const std::string& key,
                                           std::chrono::milliseconds wait,
                                           const CancelCheck& cancelled);
  // The value is a decimal integer; an absent key counts as 0. INVALID_ARGUMENT when the
  // existing value is not an integer.
  StatusOr<int64_t> Add(const std::string& scope, const std::string& key, int64_t delta);
  // c10d semantics: absent and expected empty, or present and equal to expected -> set to
  // desired and return it; absent otherwise -> return expected; else return the current.
  StatusOr<std::string> CompareSet(const std::string& scope, const std::string& key,
                                   const std::string& expected, const std::string& desired);
  // True when every key exists, waiting up to `wait`.
  StatusOr<bool> Wait(const std::string& scope, const std::vector<std::string>& keys,
                      std::chrono::milliseconds wait, const CancelCheck& cancelled);
  StatusOr<bool> Check(const std::string& scope, const std::vector<std::string>& keys);
  StatusOr<bool> Delete(const std::string& scope, const std::string& key);
  StatusOr<int64_t> NumKeys(const std::string& scope);

 private:
  using Keys = std::map<std::string, std::string>;
  // mu_ held. ABORTED when closed.
  StatusOr<Keys*> Find(const std::string& scope);
  // Waits (mu_ held through `lock`) until pred() or the scope closes or time runs out.
  Status WaitFor(std::unique_lock<std::mutex>& lock, const std::string& scope,
                 std::chrono::milliseconds wait, const CancelCheck& cancelled,
                 const std::function<bool(const Keys&)>& pred, bool* satisfied);

  std::mutex mu_;
  std::condition_variable cv_;
  std::map<std::string, Keys> scopes_;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_COORDINATOR_ROUND_STORE_H_
