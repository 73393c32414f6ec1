#include "server/coordinator/round_store.h"

#include <algorithm>
#include <cerrno>
#include <cstdlib>

#include <fmt/format.h>

namespace noctua {
namespace {
// Waiters wake at least this often to look at their cancel check.
constexpr std::chrono::milliseconds kPollSlice(100);
}  // namespace

void RoundStore::OpenScope(const std::string& scope) {
  std::lock_guard<std::mutex> lock(mu_);
  scopes_[scope];
}

void RoundStore::CloseScope(const std::string& scope) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    scopes_.erase(scope);
  }
  cv_.notify_all();
}

void RoundStore::CloseAll() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    scopes_.clear();
  }
  cv_.notify_all();
}

StatusOr<RoundStore::Keys*> RoundStore::Find(const std::string& scope) {
  auto it = scopes_.find(scope);
  if (it == scopes_.end()) {
    return AbortedError(fmt::format("store scope {} is closed (stale round)", scope));
  }
  return &it->second;
}

Status RoundStore::WaitFor(std::unique_lock<std::mutex>& lock, const std::string& scope,
                           std::chrono::milliseconds wait, const CancelCheck& cancelled,
                           const std::function<bool(const Keys&)>& pred, bool* satisfied) {
  const auto deadline = std::chrono::steady_clock::now() + wait;
  while (true) {
    NOCTUA_ASSIGN_OR_RETURN(Keys * keys, Find(scope));
    if (pred(*keys)) {
      *satisfied = true;
      return Status::Ok();
    }
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) {
      *satisfied = false;
      return Status::Ok();
    }
    if (cancelled && cancelled()) return CancelledError("store wait cancelled");
    cv_.wait_for(lock, std::min<std::chrono::steady_clock::duration>(deadline - now, kPollSlice));
  }
}

Status RoundStore::Set(const std::string& scope, const std::string& key, std::string value) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    NOCTUA_ASSIGN_OR_RETURN(Keys * keys, Find(scope));
    (*keys)[key] = std::move(value);
  }
  cv_.notify_all();
  return Status::Ok();
}

StatusOr<std::optional<std::string>> RoundStore::Get(const std::string& scope,
                                                     const std::string& key,
                                                     std::chrono::milliseconds wait,
                                                     const CancelCheck& cancelled) {
  std::unique_lock<std::mutex> lock(mu_);
  bool found = false;
  NOCTUA_RETURN_IF_ERROR(WaitFor(lock, scope, wait, cancelled,
                                 [&](const Keys& k) { return k.count(key) > 0; }, &found));
  if (!found) return std::optional<std::string>();
  return std::optional<std::string>(scopes_[scope][key]);
}

StatusOr<int64_t> RoundStore::Add(const std::string& scope, const std::string& key,
                                  int64_t delta) {
  int64_t value = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    NOCTUA_ASSIGN_OR_RETURN(Keys * keys, Find(scope));
    auto it = keys->find(key);
    if (it != keys->end()) {
      char* end = nullptr;
      errno = 0;
      const long long v = std::strtoll(it->second.c_str(), &end, 10);
      if (errno != 0 || end == it->second.c_str() || *end != '\0') {
        return InvalidArgumentError(fmt::format("store key {}: value is not an integer", key));
      }
      value = v;
    }
    value += delta;
    (*keys)[key] = std::to_string(value);
  }
  cv_.notify_all();
  return value;
}

StatusOr<std::string> RoundStore::CompareSet(const std::string& scope, const std::string& key,
                                             const std::string& expected,
                                             const std::string& desired) {
  std::string result;
  {
    std::lock_guard<std::mutex> lock(mu_);
    NOCTUA_ASSIGN_OR_RETURN(Keys * keys, Find(scope));
    auto it = keys->find(key);
    if (it == keys->end()) {
      if (!expected.empty()) return expected;
      (*keys)[key] = desired;
      result = desired;
    } else if (it->second == expected) {
      it->second = desired;
      result = desired;
    } else {
      return it->second;
    }
  }
  cv_.notify_all();
  return result;
}

StatusOr<bool> RoundStore::Wait(const std::string& scope, const std::vector<std::string>& keys,
                                std::chrono::milliseconds wait, const CancelCheck& cancelled) {
  std::unique_lock<std::mutex> lock(mu_);
  bool ready = false;
  NOCTUA_RETURN_IF_ERROR(WaitFor(lock, scope, wait, cancelled,
                                 [&](const Keys& k) {
                                   return std::all_of(keys.begin(), keys.end(), [&](const std::string& key) {
                                     return k.count(key) > 0;
                                   });
                                 },
                                 &ready));
  return ready;
}

StatusOr<bool> RoundStore::Check(const std::string& scope, const std::vector<std::string>& keys) {
  std::lock_guard<std::mutex> lock(mu_);
  NOCTUA_ASSIGN_OR_RETURN(Keys * k, Find(scope));
  for (const std::string& key : keys) {
    if (!k->count(key)) return false;
  }
  return true;
}

StatusOr<bool> RoundStore::Delete(const std::string& scope, const std::string& key) {
  std::lock_guard<std::mutex> lock(mu_);
  NOCTUA_ASSIGN_OR_RETURN(Keys * k, Find(scope));
  return k->erase(key) > 0;
}

StatusOr<int64_t> RoundStore::NumKeys(const std::string& scope) {
  std::lock_guard<std::mutex> lock(mu_);
  NOCTUA_ASSIGN_OR_RETURN(Keys * k, Find(scope));
  return static_cast<int64_t>(k->size());
}

}  // namespace noctua
