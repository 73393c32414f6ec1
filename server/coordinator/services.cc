#include "server/coordinator/services.h"

#include <chrono>

#include "proto/convert/status_convert.h"

namespace noctua {
namespace {

using std::chrono::milliseconds;

constexpr int kMaxWaitMs = 10000;

milliseconds WaitOf(int32_t wait_ms) {
  return milliseconds(std::max(0, std::min(wait_ms, kMaxWaitMs)));
}

// Runs `body` (returning Status) after the token check.
template <typename Body>
grpc::Status Guarded(const TokenChecker* auth, const grpc::ServerContext* ctx, Body&& body) {
  if (Status s = auth->Check(*ctx); !s.ok()) return ToGrpcStatus(s);
  return ToGrpcStatus(body());
}

// Copies a StatusOr's value into *out.
template <typename T>
Status Take(StatusOr<T> result, T* out) {
  if (!result.ok()) return result.status();
  *out = std::move(*result);
  return Status::Ok();
}

bool IsTerminal(v1::JobState s) {
  return s == v1::JOB_SUCCEEDED || s == v1::JOB_FAILED || s == v1::JOB_CANCELLED;
}

}  // namespace

// ---- Jobs ---------------------------------------------------------------------------------

grpc::Status JobsService::SubmitJob(grpc::ServerContext* ctx, const v1::SubmitJobRequest* req,
                                    v1::SubmitJobResponse* resp) {
  return Guarded(auth_, ctx, [&] {
    StatusOr<v1::JobStatus> st = store_->Submit(req->spec());
    if (!st.ok()) return st.status();
    resp->set_job_id(st->job_id());
    *resp->mutable_status() = std::move(*st);
    return Status::Ok();
  });
}

grpc::Status JobsService::GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* req,
                                 v1::JobStatus* resp) {
  return Guarded(auth_, ctx, [&] { return Take(store_->Get(req->job_id()), resp); });
}

grpc::Status JobsService::ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                                   v1::ListJobsResponse* resp) {
  return Guarded(auth_, ctx, [&] {
    for (v1::JobStatus& st : store_->List(req->include_finished())) *resp->add_jobs() = std::move(st);
    return Status::Ok();
  });
}

grpc::Status JobsService::WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                                   grpc::ServerWriter<v1::JobEvent>* writer) {
  return Guarded(auth_, ctx, [&] {
    uint64_t cursor = 0;
    while (true) {
      StatusOr<std::vector<v1::JobEvent>> events = store_->WatchNext(
          req->job_id(), &cursor, milliseconds(1000), [ctx] { return ctx->IsCancelled(); });
      if (!events.ok()) return events.status();
      for (const v1::JobEvent& e : *events) {
        if (!writer->Write(e)) return Status::Ok();  // the client went away
        if (IsTerminal(e.status().state())) return Status::Ok();
      }
      if (ctx->IsCancelled()) return Status::Ok();
    }
  });
}

grpc::Status JobsService::CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                                    v1::JobStatus* resp) {
  return Guarded(auth_, ctx,
                 [&] { return Take(store_->Cancel(req->job_id(), req->reason()), resp); });
}

// ---- Workers ------------------------------------------------------------------------------

grpc::Status WorkersService::Join(grpc::ServerContext* ctx, const v1::JoinRequest* req,
                                  v1::JoinResponse* resp) {
  return Guarded(auth_, ctx, [&] {
    return Take(store_->Join(*req, WaitOf(req->wait_ms()), [ctx] { return ctx->IsCancelled(); }),
                resp);
  });
}

grpc::Status WorkersService::Heartbeat(grpc::ServerContext* ctx, const v1::HeartbeatRequest* req,
                                       v1::HeartbeatResponse* resp) {
  return Guarded(auth_, ctx, [&] { return Take(store_->Heartbeat(*req), resp); });
}

grpc::Status WorkersService::GetAssignment(grpc::ServerContext* ctx,
                                           const v1::GetAssignmentRequest* req,
                                           v1::Assignment* resp) {
  return Guarded(auth_, ctx, [&] { return Take(store_->GetAssignment(*req), resp); });
}

grpc::Status WorkersService::ReportProgress(grpc::ServerContext* ctx,
                                            const v1::ProgressReport* req, v1::ProgressAck* resp) {
  return Guarded(auth_, ctx, [&] { return Take(store_->ReportProgress(*req), resp); });
}

grpc::Status WorkersService::CommitCheckpoint(grpc::ServerContext* ctx,
                                              const v1::CommitCheckpointRequest* req,
                                              v1::CommitCheckpointResponse* resp) {
  return Guarded(auth_, ctx, [&] { return Take(store_->Commit(*req), resp); });
}

grpc::Status WorkersService::Leave(grpc::ServerContext* ctx, const v1::LeaveRequest* req,
                                   v1::LeaveResponse*) {
  return Guarded(auth_, ctx, [&] { return store_->Leave(*req); });
}

// ---- Store --------------------------------------------------------------------------------

grpc::Status WorkersService::StoreSet(grpc::ServerContext* ctx, const v1::StoreSetRequest* req,
                                      v1::StoreSetResponse*) {
  return Guarded(auth_, ctx, [&] {
    NOCTUA_ASSIGN_OR_RETURN(std::string scope, store_->StoreScope(req->scope()));
    return store_->round_store().Set(scope, req->key(), req->value());
  });
}

grpc::Status WorkersService::StoreGet(grpc::ServerContext* ctx, const v1::StoreGetRequest* req,
                                      v1::StoreGetResponse* resp) {
  return Guarded(auth_, ctx, [&]() -> Status {
    NOCTUA_ASSIGN_OR_RETURN(std::string scope, store_->StoreScope(req->scope()));
    NOCTUA_ASSIGN_OR_RETURN(
        std::optional<std::string> value,
        store_->round_store().Get(scope, req->key(), WaitOf(req->wait_ms()),
                                  [ctx] { return ctx->IsCancelled(); }));
    resp->set_found(value.has_value());
    if (value) resp->set_value(std::move(*value));
    return Status::Ok();
  });
}

grpc::Status WorkersService::StoreAdd(grpc::ServerContext* ctx, const v1::StoreAddRequest* req,
                                      v1::StoreAddResponse* resp) {
  return Guarded(auth_, ctx, [&]() -> Status {
    NOCTUA_ASSIGN_OR_RETURN(std::string scope, store_->StoreScope(req->scope()));
    NOCTUA_ASSIGN_OR_RETURN(int64_t v, store_->round_store().Add(scope, req->key(), req->delta()));
    resp->set_value(v);
    return Status::Ok();
  });
}

grpc::Status WorkersService::StoreCompareSet(grpc::ServerContext* ctx,
                                             const v1::StoreCompareSetRequest* req,
                                             v1::StoreCompareSetResponse* resp) {
  return Guarded(auth_, ctx, [&]() -> Status {
    NOCTUA_ASSIGN_OR_RETURN(std::string scope, store_->StoreScope(req->scope()));
    NOCTUA_ASSIGN_OR_RETURN(std::string v, store_->round_store().CompareSet(
                                               scope, req->key(), req->expected(), req->desired()));
    resp->set_value(std::move(v));
    return Status::Ok();
  });
}

grpc::Status WorkersService::StoreWait(grpc::ServerContext* ctx, const v1::StoreWaitRequest* req,
                                       v1::StoreWaitResponse* resp) {
  return Guarded(auth_, ctx, [&]() -> Status {
    NOCTUA_ASSIGN_OR_RETURN(std::string scope, store_->StoreScope(req->scope()));
    std::vector<std::string> keys(req->keys().begin(), req->keys().end());
    NOCTUA_ASSIGN_OR_RETURN(bool ready,
                            store_->round_store().Wait(scope, keys, WaitOf(req->wait_ms()),
                                                       [ctx] { return ctx->IsCancelled(); }));
    resp->set_ready(ready);
    return Status::Ok();
  });
}

grpc::Status WorkersService::StoreCheck(grpc::ServerContext* ctx, const v1::StoreCheckRequest* req,
                                        v1::StoreCheckResponse* resp) {
  return Guarded(auth_, ctx, [&]() -> Status {
    NOCTUA_ASSIGN_OR_RETURN(std::string scope, store_->StoreScope(req->scope()));
    std::vector<std::string> keys(req->keys().begin(), req->keys().end());
    NOCTUA_ASSIGN_OR_RETURN(bool ready, store_->round_store().Check(scope, keys));
    resp->set_ready(ready);
    return Status::Ok();
  });
}

grpc::Status WorkersService::StoreDelete(grpc::ServerContext* ctx,
                                         const v1::StoreDeleteRequest* req,
                                         v1::StoreDeleteResponse* resp) {
  return Guarded(auth_, ctx, [&]() -> Status {
    NOCTUA_ASSIGN_OR_RETURN(std::string scope, store_->StoreScope(req->scope()));
    NOCTUA_ASSIGN_OR_RETURN(bool deleted, store_->round_store().Delete(scope, req->key()));
    resp->set_deleted(deleted);
    return Status::Ok();
  });
}

grpc::Status WorkersService::StoreNumKeys(grpc::ServerContext* ctx,
                                          const v1::StoreNumKeysRequest* req,
                                          v1::StoreNumKeysResponse* resp) {
  return Guarded(auth_, ctx, [&]() -> Status {
    NOCTUA_ASSIGN_OR_RETURN(std::string scope, store_->StoreScope(req->scope()));
    NOCTUA_ASSIGN_OR_RETURN(int64_t n, store_->round_store().NumKeys(scope));
    resp->set_count(n);
    return Status::Ok();
  });
}

}  // namespace noctua
