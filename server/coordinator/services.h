// The coordinator's gRPC services: thin adapters from noctua.v1.Jobs and noctua.v1.Workers
// onto the JobStore. Every method checks its service's role token first (rpc/token.h:
// UNAUTHENTICATED, or PERMISSION_DENIED for the other role's token).
// Thread-safety: gRPC calls the methods concurrently; the JobStore synchronises.
#ifndef NOCTUA_SERVER_COORDINATOR_SERVICES_H_
#define NOCTUA_SERVER_COORDINATOR_SERVICES_H_

#include "noctua/v1/jobs.grpc.pb.h"
#include "noctua/v1/workers.grpc.pb.h"
#include "server/coordinator/job_store.h"
#include "rpc/token.h"

namespace noctua {

class JobsService final : public v1::Jobs::Service {
 public:
  // Neither pointer is owned; both must outlive the service.
  JobsService(JobStore* store, const TokenChecker* auth) : store_(store), auth_(auth) {}

  grpc::Status SubmitJob(grpc::ServerContext* ctx, const v1::SubmitJobRequest* req,
                         v1::SubmitJobResponse* resp) override;
  grpc::Status GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* req,
                      v1::JobStatus* resp) override;
  grpc::Status ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req,
                        v1::ListJobsResponse* resp) override;
  grpc::Status WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req,
                        grpc::ServerWriter<v1::JobEvent>* writer) override;
  grpc::Status CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req,
                         v1::JobStatus* resp) override;

 private:
  JobStore* store_;
  const TokenChecker* auth_;
};

class WorkersService final : public v1::Workers::Service {
 public:
  WorkersService(JobStore* store, const TokenChecker* auth) : store_(store), auth_(auth) {}

  grpc::Status Join(grpc::ServerContext* ctx, const v1::JoinRequest* req,
                    v1::JoinResponse* resp) override;
  grpc::Status Heartbeat(grpc::ServerContext* ctx, const v1::HeartbeatRequest* req,
                         v1::HeartbeatResponse* resp) override;
  grpc::Status GetAssignment(grpc::ServerContext* ctx, const v1::GetAssignmentRequest* req,
                             v1::Assignment* resp) override;
  grpc::Status ReportProgress(grpc::ServerContext* ctx, const v1::ProgressReport* req,
                              v1::ProgressAck* resp) override;
  grpc::Status CommitCheckpoint(grpc::ServerContext* ctx, const v1::CommitCheckpointRequest* req,
                                v1::CommitCheckpointResponse* resp) override;
  grpc::Status Leave(grpc::ServerContext* ctx, const v1::LeaveRequest* req,
                     v1::LeaveResponse* resp) override;

  grpc::Status StoreSet(grpc::ServerContext* ctx, const v1::StoreSetRequest* req,
                        v1::StoreSetResponse* resp) override;
  grpc::Status StoreGet(grpc::ServerContext* ctx, const v1::StoreGetRequest* req,
                        v1::StoreGetResponse* resp) override;
  grpc::Status StoreAdd(grpc::ServerContext* ctx, const v1::StoreAddRequest* req,
                        v1::StoreAddResponse* resp) override;
  grpc::Status StoreCompareSet(grpc::ServerContext* ctx, const v1::StoreCompareSetRequest* req,
                               v1::StoreCompareSetResponse* resp) override;
  grpc::Status StoreWait(grpc::ServerContext* ctx, const v1::StoreWaitRequest* req,
                         v1::StoreWaitResponse* resp) override;
  grpc::Status StoreCheck(grpc::ServerContext* ctx, const v1::StoreCheckRequest* req,
                          v1::StoreCheckResponse* resp) override;
  grpc::Status StoreDelete(grpc::ServerContext* ctx, const v1::StoreDeleteRequest* req,
                           v1::StoreDeleteResponse* resp) override;
  grpc::Status StoreNumKeys(grpc::ServerContext* ctx, const v1::StoreNumKeysRequest* req,
                            v1::StoreNumKeysResponse* resp) override;

 private:
  JobStore* store_;
  const TokenChecker* auth_;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_COORDINATOR_SERVICES_H_
