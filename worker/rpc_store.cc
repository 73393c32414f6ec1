#include "worker/rpc_store.h"

#include <stdexcept>

#include <fmt/format.h>

namespace noctua {
namespace {

using Ms = std::chrono::milliseconds;
constexpr Ms kPoll(1000);
constexpr Ms kCallSlack(10000);

std::string Bytes(const std::vector<uint8_t>& v) { return std::string(v.begin(), v.end()); }
std::vector<uint8_t> Bytes(const std::string& s) { return std::vector<uint8_t>(s.begin(), s.end()); }

}  // namespace

RpcStore::RpcStore(CoordinatorClient* client, v1::WorkerScope scope, Ms timeout,
                   std::function<bool()> abandon)
    : c10d::Store(timeout), client_(client), scope_(std::move(scope)), abandon_(std::move(abandon)) {}

void RpcStore::Fail(const std::string& op, const Status& status) const {
  throw std::runtime_error(fmt::format("store {} (round {}): {}", op, scope_.round(), status.ToString()));
}

void RpcStore::CheckContinue(const std::string& op,
                             std::chrono::steady_clock::time_point deadline) const {
  if (abandon_ && abandon_()) Fail(op, AbortedError("the round was abandoned"));
  if (std::chrono::steady_clock::now() >= deadline) {
    Fail(op, DeadlineExceededError(fmt::format("timed out after {} ms", timeout_.count())));
  }
}

void RpcStore::set(const std::string& key, const std::vector<uint8_t>& value) {
  v1::StoreSetRequest req;
  *req.mutable_scope() = scope_;
  req.set_key(key);
  req.set_value(Bytes(value));
  v1::StoreSetResponse resp;
  Status s = client_->Call(&v1::Workers::Stub::StoreSet, req, &resp, kCallSlack, true, abandon_);
  if (!s.ok()) Fail("set " + key, s);
}

std::vector<uint8_t> RpcStore::compareSet(const std::string& key,
                                          const std::vector<uint8_t>& expected,
                                          const std::vector<uint8_t>& desired) {
  v1::StoreCompareSetRequest req;
  *req.mutable_scope() = scope_;
  req.set_key(key);
  req.set_expected(Bytes(expected));
  req.set_desired(Bytes(desired));
  v1::StoreCompareSetResponse resp;
  Status s = client_->Call(&v1::Workers::Stub::StoreCompareSet, req, &resp, kCallSlack, true, abandon_);
  if (!s.ok()) Fail("compareSet " + key, s);
  return Bytes(resp.value());
}

std::vector<uint8_t> RpcStore::get(const std::string& key) {
  const auto deadline = std::chrono::steady_clock::now() + timeout_;
  while (true) {
    v1::StoreGetRequest req;
    *req.mutable_scope() = scope_;
    req.set_key(key);
    req.set_wait_ms(static_cast<int32_t>(kPoll.count()));
    v1::StoreGetResponse resp;
    Status s = client_->Call(&v1::Workers::Stub::StoreGet, req, &resp, kPoll + kCallSlack, true, abandon_);
    if (!s.ok()) Fail("get " + key, s);
    if (resp.found()) return Bytes(resp.value());
    CheckContinue("get " + key, deadline);
  }
}

int64_t RpcStore::add(const std::string& key, int64_t value) {
  v1::StoreAddRequest req;
  *req.mutable_scope() = scope_;
  req.set_key(key);
  req.set_delta(value);
  v1::StoreAddResponse resp;
  Status s = client_->Call(&v1::Workers::Stub::StoreAdd, req, &resp, kCallSlack, true, abandon_);
  if (!s.ok()) Fail("add " + key, s);
  return resp.value();
}

bool RpcStore::deleteKey(const std::string& key) {
  v1::StoreDeleteRequest req;
  *req.mutable_scope() = scope_;
  req.set_key(key);
  v1::StoreDeleteResponse resp;
  Status s = client_->Call(&v1::Workers::Stub::StoreDelete, req, &resp, kCallSlack, true, abandon_);
  if (!s.ok()) Fail("deleteKey " + key, s);
  return resp.deleted();
}

bool RpcStore::check(const std::vector<std::string>& keys) {
  v1::StoreCheckRequest req;
  *req.mutable_scope() = scope_;
  for (const std::string& k : keys) req.add_keys(k);
  v1::StoreCheckResponse resp;
  Status s = client_->Call(&v1::Workers::Stub::StoreCheck, req, &resp, kCallSlack, true, abandon_);
  if (!s.ok()) Fail("check", s);
  return resp.ready();
}

int64_t RpcStore::getNumKeys() {
  v1::StoreNumKeysRequest req;
  *req.mutable_scope() = scope_;
  v1::StoreNumKeysResponse resp;
  Status s = client_->Call(&v1::Workers::Stub::StoreNumKeys, req, &resp, kCallSlack, true, abandon_);
  if (!s.ok()) Fail("getNumKeys", s);
  return resp.count();
}

void RpcStore::wait(const std::vector<std::string>& keys) { wait(keys, timeout_); }

void RpcStore::wait(const std::vector<std::string>& keys, const Ms& timeout) {
  const auto deadline =
      std::chrono::steady_clock::now() + (timeout == kNoTimeout ? Ms(24L * 3600 * 1000) : timeout);
  while (true) {
    v1::StoreWaitRequest req;
    *req.mutable_scope() = scope_;
    for (const std::string& k : keys) req.add_keys(k);
    req.set_wait_ms(static_cast<int32_t>(kPoll.count()));
    v1::StoreWaitResponse resp;
    Status s = client_->Call(&v1::Workers::Stub::StoreWait, req, &resp, kPoll + kCallSlack, true, abandon_);
    if (!s.ok()) Fail("wait", s);
    if (resp.ready()) return;
    CheckContinue("wait", deadline);
  }
}

c10::intrusive_ptr<c10d::Store> RpcStore::clone() {
  return c10::make_intrusive<RpcStore>(client_, scope_, timeout_, abandon_);
}

}  // namespace noctua
