// noctua.v1.Localization (proto/noctua/v1/localization.proto) over the core Localizer.
//
// Requests are taken by gRPC's callback API and computed on a fixed pool of workers behind a
// bounded queue (work_queue.h): a request that finds the queue full is answered
// RESOURCE_EXHAUSTED at once; a request whose deadline passed (or whose client went away)
// while it waited is answered without being computed. Each request runs on the model snapshot
// it took when it started (model_holder.h), so a hot reload never fails a request in flight.
// Keyframes live in a KeyframeCache; concurrent requests against one keyframe share one
// PreparedFrame. Every RPC is counted in the MetricsRegistry (docs/localization.md lists the
// series).
// Thread-safety: the service is called by gRPC's threads; its methods are thread-safe.
// Lifetime: Shutdown() (or the destructor) after the gRPC server has stopped: it runs what is
// still queued and joins the workers and reload threads.
#ifndef NOCTUA_SERVER_LOCALIZER_LOCALIZATION_SERVICE_H_
#define NOCTUA_SERVER_LOCALIZER_LOCALIZATION_SERVICE_H_

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/geometry/frames.h"
#include "core/geometry/ransac.h"
#include "core/util/cancellation.h"
#include "noctua/v1/localization.grpc.pb.h"
#include "proto/convert/localization_convert.h"
#include "rpc/token.h"
#include "server/localizer/keyframe_cache.h"
#include "server/localizer/metrics.h"
#include "server/localizer/model_holder.h"
#include "server/localizer/work_queue.h"

namespace noctua {

struct LocalizationServiceOptions {
  int workers = 2;           // threads computing requests
  int queue_capacity = 32;   // requests waiting for a worker (more: RESOURCE_EXHAUSTED)
  int max_batch = 64;        // requests in one LocalizeBatch call
  int max_keyframes = 256;   // keyframe cache, count
  int64_t max_keyframe_bytes = int64_t{512} << 20;  // keyframe cache, bytes
  LocalizationLimits limits;  // size_multiple is taken from the serving model
  RansacOptions ransac;       // defaults for fields a request leaves unset
  CameraMounting mounting = CameraMounting::InTheDark();  // for the vehicle-frame pose
  // ReloadModel may name checkpoints only inside this directory (regular files of at most
  // max_checkpoint_bytes); empty: it may switch methods but names no file.
  std::string model_dir;
  int64_t max_checkpoint_bytes = int64_t{4} << 30;
  // The most wall time one request may compute, whatever deadline its client sets (its own
  // deadline stops it sooner): the pipeline checks between stages and inside its loops
  // (core/util/cancellation.h) and the request ends DEADLINE_EXCEEDED. 0: no bound.
  double max_request_seconds = 60;
  // Called after every successful model load (from the loading thread), e.g. to set health.
  std::function<void(const LoadedModel&)> on_load;
};

// The localizer's two roles (rpc/token.h): the robots' token opens localization, keyframes
// and GetModelInfo; the admin token opens ReloadModel alone, which is refused while no admin
// token is set (SIGHUP reloads the --checkpoint instead). Each token is PERMISSION_DENIED on
// the other role's RPCs, so a robot's credential cannot swap the served model.
struct LocalizerAuth {
  TokenChecker localize;  // no token: the localization RPCs are open
  TokenChecker admin;     // no token: ReloadModel is disabled
};

class LocalizationService final : public v1::Localization::CallbackService {
 public:
  // `models` and `metrics` are not owned and must outlive the service.
  LocalizationService(LocalizationServiceOptions options, ModelHolder* models, LocalizerAuth auth,
                      MetricsRegistry* metrics);
  ~LocalizationService() override;

  // Loads `spec` (hot reload; SIGHUP and ReloadModel both come here), logs and counts the
  // outcome. On error the previous model keeps serving.
  Status Reload(const LocalizerSpec& spec);

  // Runs the queued requests to the end and joins all threads. Idempotent.
  void Shutdown();

  const LocalizationServiceOptions& options() const { return options_; }
  KeyframeCache& keyframes() { return cache_; }

  grpc::ServerUnaryReactor* LocalizePair(grpc::CallbackServerContext* context,
                                         const v1::LocalizePairRequest* request,
                                         v1::LocalizePairResponse* response) override;
  grpc::ServerUnaryReactor* LocalizeBatch(grpc::CallbackServerContext* context,
                                          const v1::LocalizeBatchRequest* request,
                                          v1::LocalizeBatchResponse* response) override;
  grpc::ServerUnaryReactor* RegisterKeyframe(grpc::CallbackServerContext* context,
                                             const v1::RegisterKeyframeRequest* request,
                                             v1::RegisterKeyframeResponse* response) override;
  grpc::ServerUnaryReactor* UnregisterKeyframe(grpc::CallbackServerContext* context,
                                               const v1::UnregisterKeyframeRequest* request,
                                               v1::UnregisterKeyframeResponse* response) override;
  grpc::ServerUnaryReactor* GetModelInfo(grpc::CallbackServerContext* context,
                                         const v1::GetModelInfoRequest* request,
                                         v1::ModelInfo* response) override;
  grpc::ServerUnaryReactor* ReloadModel(grpc::CallbackServerContext* context,
                                        const v1::ReloadModelRequest* request,
                                        v1::ReloadModelResponse* response) override;

 private:
  using Clock = std::chrono::steady_clock;

  void DeclareMetrics();
  // Answers and counts one RPC.
  void Finish(grpc::ServerUnaryReactor* reactor, const char* rpc, Clock::time_point start,
              const Status& status);
  // Not OK when the request should not be computed any more (deadline passed, cancelled).
  Status CheckStillWanted(const grpc::CallbackServerContext& context) const;
  // What stops a request's computation midway: its client's deadline or max_request_seconds
  // after `start`, whichever is sooner, and the client cancelling (also what gRPC does to
  // the calls in flight once the shutdown grace has passed).
  Cancellation RequestCancellation(const grpc::CallbackServerContext& context,
                                   Clock::time_point start) const;
  // Counts a status of a computation that a Cancellation stopped.
  void CountIfAbandoned(const Status& status);
  // The pipeline for one request on one model snapshot.
  Status Localize(const grpc::CallbackServerContext& context,
                  const v1::LocalizePairRequest& request, double queue_ms,
                  v1::LocalizePairResponse* response);
  Status Register(const v1::RegisterKeyframeRequest& request,
                  v1::RegisterKeyframeResponse* response);
  void ObserveStages(const v1::StageTimings& timings);

  const LocalizationServiceOptions options_;
  ModelHolder* const models_;
  const TokenChecker auth_;   // the localize role
  const TokenChecker admin_;  // ReloadModel
  MetricsRegistry* const metrics_;
  KeyframeCache cache_;
  WorkQueue queue_;
  std::mutex admin_mu_;
  std::vector<std::thread> admin_threads_;  // the last ReloadModel call's (joined by the next)
  std::atomic<bool> reloading_{false};      // one ReloadModel at a time
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_LOCALIZATION_SERVICE_H_
