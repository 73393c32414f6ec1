// CoordinatorClient: the worker's calls to noctua.v1.Workers, with the shared token on every
// call, a deadline per call (calls wait for a connection up to it), and retries while the
// coordinator is unreachable (restarting): UNAVAILABLE and DEADLINE_EXCEEDED are retried with
// backoff for up to `unavailable_budget_s`, unless the caller's cancel check turns true.
// Thread-safety: all methods may be called concurrently (gRPC stubs are thread-safe).
#ifndef NOCTUA_WORKER_COORDINATOR_CLIENT_H_
#define NOCTUA_WORKER_COORDINATOR_CLIENT_H_

#include <algorithm>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "core/util/status.h"
#include "noctua/v1/workers.grpc.pb.h"
#include "proto/convert/status_convert.h"
#include "rpc/token.h"

namespace noctua {

class CoordinatorClient {
 public:
  using Cancel = std::function<bool()>;
  using Ms = std::chrono::milliseconds;

  CoordinatorClient(std::shared_ptr<grpc::Channel> channel, std::string token,
                    double unavailable_budget_s)
      : stub_(v1::Workers::NewStub(channel)),
        token_(std::move(token)),
        budget_(std::chrono::duration_cast<Ms>(std::chrono::duration<double>(unavailable_budget_s))) {}

  // One RPC: `deadline` per attempt; with `retry`, transient failures are retried.
  template <typename Req, typename Resp>
  Status Call(grpc::Status (v1::Workers::Stub::*method)(grpc::ClientContext*, const Req&, Resp*),
              const Req& req, Resp* resp, Ms deadline, bool retry, const Cancel& cancel = {}) {
    const auto give_up = std::chrono::steady_clock::now() + budget_;
    Ms backoff(50);
    while (true) {
      grpc::ClientContext ctx;
      AddToken(&ctx, token_);
      ctx.set_deadline(std::chrono::system_clock::now() + deadline);
      // Wait (up to the deadline) for a connection rather than failing at once: a waiting
      // call keeps the channel reconnecting, so a restarted coordinator is reached as soon
      // as it listens (fail-fast calls leave reconnection to gRPC's 5 s backup poller).
      ctx.set_wait_for_ready(true);
      const grpc::Status s = (stub_.get()->*method)(&ctx, req, resp);
      if (s.ok()) return Status::Ok();
      const bool transient = s.error_code() == grpc::StatusCode::UNAVAILABLE ||
                             s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
      if (!retry || !transient || std::chrono::steady_clock::now() >= give_up ||
          (cancel && cancel())) {
        return FromGrpcStatus(s);
      }
      std::this_thread::sleep_for(backoff);
      backoff = std::min(backoff * 2, Ms(1000));
    }
  }

  StatusOr<v1::JoinResponse> Join(const v1::JoinRequest& req, const Cancel& cancel) {
    v1::JoinResponse resp;
    NOCTUA_RETURN_IF_ERROR(Call(&v1::Workers::Stub::Join, req, &resp, Ms(req.wait_ms()) + Ms(10000),
                                true, cancel));
    return resp;
  }
  // One attempt: the heartbeat thread has its own loop.
  StatusOr<v1::HeartbeatResponse> Heartbeat(const v1::HeartbeatRequest& req, Ms deadline) {
    v1::HeartbeatResponse resp;
    NOCTUA_RETURN_IF_ERROR(Call(&v1::Workers::Stub::Heartbeat, req, &resp, deadline, false));
    return resp;
  }
  StatusOr<v1::Assignment> GetAssignment(const v1::GetAssignmentRequest& req, const Cancel& cancel) {
    v1::Assignment resp;
    NOCTUA_RETURN_IF_ERROR(
        Call(&v1::Workers::Stub::GetAssignment, req, &resp, Ms(30000), true, cancel));
    return resp;
  }
  StatusOr<v1::ProgressAck> ReportProgress(const v1::ProgressReport& req) {
    v1::ProgressAck resp;
    NOCTUA_RETURN_IF_ERROR(Call(&v1::Workers::Stub::ReportProgress, req, &resp, Ms(5000), false));
    return resp;
  }
  StatusOr<v1::CommitCheckpointResponse> Commit(const v1::CommitCheckpointRequest& req,
                                                const Cancel& cancel) {
    v1::CommitCheckpointResponse resp;
    NOCTUA_RETURN_IF_ERROR(
        Call(&v1::Workers::Stub::CommitCheckpoint, req, &resp, Ms(60000), true, cancel));
    return resp;
  }
  Status Leave(const v1::LeaveRequest& req) {
    v1::LeaveResponse resp;
    return Call(&v1::Workers::Stub::Leave, req, &resp, Ms(5000), false);
  }

  const std::string& token() const { return token_; }

 private:
  std::unique_ptr<v1::Workers::Stub> stub_;
  std::string token_;
  Ms budget_;
};

}  // namespace noctua

#endif  // NOCTUA_WORKER_COORDINATOR_CLIENT_H_
