#include "server/localizer/localization_service.h"

#include <atomic>
#include <exception>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/util/paths.h"
#include "proto/convert/status_convert.h"

namespace noctua {
namespace {

double MsBetween(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

StageTimings Minus(StageTimings a, const StageTimings& b) {
  a.decode_ms -= b.decode_ms;
  a.disparity_ms -= b.disparity_ms;
  a.networks_ms -= b.networks_ms;
  a.matching_ms -= b.matching_ms;
  a.ransac_ms -= b.ransac_ms;
  return a;
}

// Localizer calls are not supposed to throw; if one does (a torch error it failed to catch),
// the request fails with INTERNAL instead of taking the server down.
template <typename Fn>
auto Guarded(const char* stage, Fn&& fn) -> decltype(fn()) {
  try {
    return fn();
  } catch (const std::exception& e) {
    return InternalError(fmt::format("{}: {}", stage, e.what()));
  }
}

constexpr const char* kRequests = "noctua_localizer_requests_total";
constexpr const char* kDuration = "noctua_localizer_request_duration_seconds";
constexpr const char* kStages = "noctua_localizer_stage_duration_seconds";
constexpr const char* kOutcomes = "noctua_localizer_outcomes_total";
constexpr const char* kRejected = "noctua_localizer_rejected_total";
constexpr const char* kComputed = "noctua_localizer_computed_total";
constexpr const char* kAbandoned = "noctua_localizer_abandoned_total";
constexpr const char* kLoads = "noctua_localizer_model_loads_total";
constexpr const char* kModelInfo = "noctua_localizer_model_info";

}  // namespace

LocalizationService::LocalizationService(LocalizationServiceOptions options, ModelHolder* models,
                                         LocalizerAuth auth, MetricsRegistry* metrics)
    : options_(std::move(options)),
      models_(models),
      auth_(std::move(auth.localize)),
      admin_(std::move(auth.admin)),
      metrics_(metrics),
      cache_(options_.max_keyframes, options_.max_keyframe_bytes),
      queue_(options_.workers, options_.queue_capacity) {
  DeclareMetrics();
  if (std::shared_ptr<const LoadedModel> m = models_->Current()) {
    metrics_->Set(kModelInfo,
                  {{"method", std::string(m->localizer->method())},
                   {"model_version", m->localizer->model_version()}},
                  1);
  }
}

LocalizationService::~LocalizationService() { Shutdown(); }

void LocalizationService::Shutdown() {
  queue_.Stop();
  std::vector<std::thread> threads;
  {
    std::lock_guard<std::mutex> lock(admin_mu_);
    threads.swap(admin_threads_);
  }
  for (std::thread& t : threads) t.join();
}

void LocalizationService::DeclareMetrics() {
  MetricsRegistry& m = *metrics_;
  m.DeclareCounter(kRequests, "RPCs answered, by method and status code.");
  m.DeclareHistogram(kDuration, "RPC latency from arrival to answer (seconds), by method.");
  m.DeclareHistogram(kStages,
                     "Time per pipeline stage of LocalizePair requests (seconds): queue, decode, "
                     "disparity, networks, matching, ransac.");
  m.DeclareCounter(kOutcomes, "Localization results by outcome (localized, too few inliers, ...).");
  m.DeclareCounter(kRejected,
                   "Requests answered without computing them: queue_full (RESOURCE_EXHAUSTED), "
                   "expired (deadline passed while queued), cancelled.");
  m.DeclareCounter(kComputed, "LocalizePair requests (batch items included) that ran the pipeline.");
  m.DeclareCounter(kAbandoned,
                   "Requests stopped midway through the pipeline, by reason: deadline (the "
                   "client's or --max-request-seconds) or cancelled (by the client, or at "
                   "shutdown after the grace).");
  m.DeclareCounter(kLoads, "Model loads (startup, SIGHUP, ReloadModel) by result: ok or refused.");
  m.DeclareGauge(kModelInfo, "The model now serving (value 1; labels say which).");
  m.DeclareGaugeCallback("noctua_localizer_queue_depth", "Requests waiting for a worker.",
                         [this] { return static_cast<double>(queue_.queued()); });
  m.DeclareGaugeCallback("noctua_localizer_queue_capacity", "Size of the request queue.",
                         [this] { return static_cast<double>(queue_.capacity()); });
  m.DeclareGaugeCallback("noctua_localizer_workers_busy", "Workers computing a request.",
                         [this] { return static_cast<double>(queue_.running()); });
  m.DeclareGaugeCallback("noctua_localizer_keyframes", "Keyframes in the cache.",
                         [this] { return static_cast<double>(cache_.size()); });
  m.DeclareGaugeCallback("noctua_localizer_keyframe_bytes",
                         "Bytes held by the keyframe cache (images and prepared state).",
                         [this] { return static_cast<double>(cache_.bytes()); });
  m.DeclareCounterCallback("noctua_localizer_keyframe_hits_total",
                           "Keyframe uses that found the prepared state ready (or being made).",
                           [this] { return static_cast<double>(cache_.hits()); });
  m.DeclareCounterCallback("noctua_localizer_keyframe_misses_total",
                           "Keyframe uses that had to prepare the keyframe.",
                           [this] { return static_cast<double>(cache_.misses()); });
  m.DeclareCounterCallback("noctua_localizer_keyframe_evictions_total",
                           "Keyframes evicted (least recently used first).",
                           [this] { return static_cast<double>(cache_.evictions()); });
}

void LocalizationService::Finish(grpc::ServerUnaryReactor* reactor, const char* rpc,
                                 Clock::time_point start, const Status& status) {
  metrics_->Increment(kRequests, {{"method", rpc}, {"code", std::string(StatusCodeName(status.code()))}});
  metrics_->Observe(kDuration, {{"method", rpc}}, MsBetween(start, Clock::now()) / 1e3);
  if (!status.ok()) spdlog::debug("{}: {}", rpc, status.ToString());
  reactor->Finish(ToGrpcStatus(status));
}

Status LocalizationService::CheckStillWanted(const grpc::CallbackServerContext& context) const {
  if (context.deadline() <= std::chrono::system_clock::now()) {
    metrics_->Increment(kRejected, {{"reason", "expired"}});
    return DeadlineExceededError("the deadline passed before the request was computed");
  }
  if (context.IsCancelled()) {
    metrics_->Increment(kRejected, {{"reason", "cancelled"}});
    return CancelledError("the client cancelled the request before it was computed");
  }
  return Status::Ok();
}

Cancellation LocalizationService::RequestCancellation(const grpc::CallbackServerContext& context,
                                                      Clock::time_point start) const {
  // The client's deadline is on the system clock (infinite when it set none); the pipeline
  // compares against the monotonic clock.
  const auto client_left = context.deadline() - std::chrono::system_clock::now();
  Clock::time_point deadline = Clock::time_point::max();
  if (client_left < std::chrono::hours(24 * 365)) {
    deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(client_left);
  }
  if (options_.max_request_seconds > 0) {
    deadline = std::min(deadline, start + std::chrono::duration_cast<Clock::duration>(
                                              std::chrono::duration<double>(
                                                  options_.max_request_seconds)));
  }
  return Cancellation(deadline, [&context] { return context.IsCancelled(); },
                      "the client cancelled the request (or the server is shutting down)");
}

void LocalizationService::CountIfAbandoned(const Status& status) {
  if (status.message().find(": abandoned, ") == std::string::npos) return;
  if (status.code() == StatusCode::kDeadlineExceeded) {
    metrics_->Increment(kAbandoned, {{"reason", "deadline"}});
  } else if (status.code() == StatusCode::kCancelled) {
    metrics_->Increment(kAbandoned, {{"reason", "cancelled"}});
  }
}

void LocalizationService::ObserveStages(const v1::StageTimings& t) {
  const std::pair<const char*, double> stages[] = {
      {"queue", t.queue_ms()},         {"decode", t.decode_ms()},     {"disparity", t.disparity_ms()},
      {"networks", t.networks_ms()},   {"matching", t.matching_ms()}, {"ransac", t.ransac_ms()}};
  for (const auto& [name, ms] : stages) metrics_->Observe(kStages, {{"stage", name}}, ms / 1e3);
}

Status LocalizationService::Localize(const grpc::CallbackServerContext& context,
                                     const v1::LocalizePairRequest& request, double queue_ms,
                                     v1::LocalizePairResponse* response) {
  NOCTUA_RETURN_IF_ERROR(CheckStillWanted(context));
  std::shared_ptr<const LoadedModel> model = models_->Current();
  if (!model) return UnavailableError("no model loaded yet (health is NOT_SERVING)");
  const Localizer& localizer = *model->localizer;
  if (!request.method().empty() && request.method() != localizer.method()) {
    return FailedPreconditionError(fmt::format("method: this server serves '{}', not '{}'",
                                               localizer.method(), request.method()));
  }
  if (!request.model_version().empty() && request.model_version() != localizer.model_version()) {
    return FailedPreconditionError(fmt::format("model_version: this server serves '{}', not '{}'",
                                               localizer.model_version(), request.model_version()));
  }
  metrics_->Increment(kComputed);
  LocalizationLimits limits = options_.limits;
  limits.size_multiple = localizer.size_multiple();
  NOCTUA_ASSIGN_OR_RETURN(DecodedLocalizeRequest decoded,
                          DecodeLocalizeRequest(request, limits, options_.ransac));

  std::shared_ptr<const PreparedFrame> source;
  bool source_cached = false;
  if (decoded.source) {
    NOCTUA_ASSIGN_OR_RETURN(source, Guarded("source", [&] {
                              return localizer.Prepare(*decoded.source, FrameRole::kSource);
                            }));
  } else {
    StatusOr<KeyframeCache::Lease> lease = cache_.Acquire(decoded.source_keyframe_id, *model);
    if (!lease.ok()) {
      if (lease.status().code() == StatusCode::kNotFound) {
        return InvalidArgumentError(fmt::format(
            "source_keyframe_id: unknown keyframe '{}' (never registered, unregistered or "
            "evicted: RegisterKeyframe it again)",
            decoded.source_keyframe_id));
      }
      return lease.status().WithContext("source_keyframe_id");
    }
    NOCTUA_RETURN_IF_ERROR(CheckSameSize(lease->width, lease->height, decoded.target.left.width(),
                                         decoded.target.left.height(), "source_keyframe_id"));
    source = lease->prepared;
    source_cached = !lease->computed;
  }
  NOCTUA_RETURN_IF_ERROR(CheckCancelled("target"));
  NOCTUA_ASSIGN_OR_RETURN(std::shared_ptr<const PreparedFrame> target, Guarded("target", [&] {
                            return localizer.Prepare(decoded.target, FrameRole::kTarget);
                          }));
  NOCTUA_ASSIGN_OR_RETURN(LocalizationResult result, Guarded("match", [&] {
                            return model->Match(*source, *target, decoded.ransac);
                          }));
  // The result's timings hold both frames' Prepare and the match; a cached keyframe's Prepare
  // was not spent on this request.
  StageTimings timings = source_cached ? Minus(result.timings, source->timings()) : result.timings;
  timings.decode_ms += decoded.decode_ms;
  EncodeLocalizeResponse(result, timings, queue_ms, source_cached, decoded.include_matches,
                         options_.mounting, response);
  metrics_->Increment(kOutcomes, {{"outcome", response->outcome_name()}});
  ObserveStages(response->timings());
  return Status::Ok();
}

grpc::ServerUnaryReactor* LocalizationService::LocalizePair(grpc::CallbackServerContext* context,
                                                            const v1::LocalizePairRequest* request,
                                                            v1::LocalizePairResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const Clock::time_point start = Clock::now();
  if (Status s = auth_.Check(*context); !s.ok()) {
    Finish(reactor, "LocalizePair", start, s);
    return reactor;
  }
  if (Status s = CheckStillWanted(*context); !s.ok()) {
    Finish(reactor, "LocalizePair", start, s);
    return reactor;
  }
  const bool queued = queue_.TrySubmit([this, context, request, response, reactor, start] {
    const double queue_ms = MsBetween(start, Clock::now());
    const Cancellation cancellation = RequestCancellation(*context, start);
    CancellationScope scope(&cancellation);
    const Status s = Localize(*context, *request, queue_ms, response);
    CountIfAbandoned(s);
    Finish(reactor, "LocalizePair", start, s);
  });
  if (!queued) {
    metrics_->Increment(kRejected, {{"reason", "queue_full"}});
    Finish(reactor, "LocalizePair", start,
           ResourceExhaustedError(fmt::format(
               "the request queue is full ({} waiting for {} workers): retry later",
               queue_.capacity(), queue_.workers())));
  }
  return reactor;
}

grpc::ServerUnaryReactor* LocalizationService::LocalizeBatch(
    grpc::CallbackServerContext* context, const v1::LocalizeBatchRequest* request,
    v1::LocalizeBatchResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const Clock::time_point start = Clock::now();
  Status early = auth_.Check(*context);
  const int n = request->requests_size();
  if (early.ok() && n == 0) early = InvalidArgumentError("requests: at least one request");
  if (early.ok() && n > options_.max_batch) {
    early = InvalidArgumentError(
        fmt::format("requests: {} requests exceed the batch limit of {} (--max-batch)", n,
                    options_.max_batch));
  }
  if (early.ok()) early = CheckStillWanted(*context);
  if (!early.ok()) {
    Finish(reactor, "LocalizeBatch", start, early);
    return reactor;
  }
  // Results are allocated up front: the workers then fill distinct elements concurrently.
  std::vector<v1::LocalizeBatchResult*> results;
  for (int i = 0; i < n; ++i) results.push_back(response->add_results());
  auto remaining = std::make_shared<std::atomic<int>>(n);
  std::vector<WorkQueue::Job> jobs;
  for (int i = 0; i < n; ++i) {
    jobs.push_back([this, context, request, reactor, start, remaining, i, result = results[i]] {
      const double queue_ms = MsBetween(start, Clock::now());
      const Cancellation cancellation = RequestCancellation(*context, start);
      CancellationScope scope(&cancellation);
      const Status s = Localize(*context, request->requests(i), queue_ms, result->mutable_response());
      CountIfAbandoned(s);
      if (!s.ok()) {
        result->clear_response();
        result->set_code(static_cast<int>(s.code()));
        result->set_error_message(s.message());
      }
      if (remaining->fetch_sub(1) == 1) Finish(reactor, "LocalizeBatch", start, Status::Ok());
    });
  }
  if (!queue_.TrySubmit(std::move(jobs))) {
    metrics_->Increment(kRejected, {{"reason", "queue_full"}});
    response->clear_results();
    Finish(reactor, "LocalizeBatch", start,
           ResourceExhaustedError(fmt::format(
               "the request queue has no room for {} requests ({} places, {} waiting): retry "
               "later or send smaller batches",
               n, queue_.capacity(), queue_.queued())));
  }
  return reactor;
}

Status LocalizationService::Register(const v1::RegisterKeyframeRequest& request,
                                     v1::RegisterKeyframeResponse* response) {
  std::shared_ptr<const LoadedModel> model = models_->Current();
  if (!model) return UnavailableError("no model loaded yet (health is NOT_SERVING)");
  LocalizationLimits limits = options_.limits;
  limits.size_multiple = model->localizer->size_multiple();
  if (!request.has_keyframe()) return InvalidArgumentError("keyframe: required");
  NOCTUA_ASSIGN_OR_RETURN(StereoFrame frame, DecodeStereoPair(request.keyframe(), limits, "keyframe"));
  NOCTUA_ASSIGN_OR_RETURN(KeyframeCache::Registration reg, Guarded("keyframe", [&] {
                            return cache_.Register(std::move(frame), *model);
                          }));
  response->set_keyframe_id(reg.id);
  response->set_already_registered(reg.already_registered);
  response->set_memory_bytes(reg.bytes);
  response->set_cached_keyframes(cache_.size());
  for (const std::string& id : reg.evicted) response->add_evicted_ids(id);
  return Status::Ok();
}

grpc::ServerUnaryReactor* LocalizationService::RegisterKeyframe(
    grpc::CallbackServerContext* context, const v1::RegisterKeyframeRequest* request,
    v1::RegisterKeyframeResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const Clock::time_point start = Clock::now();
  if (Status s = auth_.Check(*context); !s.ok()) {
    Finish(reactor, "RegisterKeyframe", start, s);
    return reactor;
  }
  const bool queued = queue_.TrySubmit([this, context, request, response, reactor, start] {
    const Cancellation cancellation = RequestCancellation(*context, start);
    CancellationScope scope(&cancellation);
    Status s = CheckStillWanted(*context);
    if (s.ok()) s = Register(*request, response);
    CountIfAbandoned(s);
    Finish(reactor, "RegisterKeyframe", start, s);
  });
  if (!queued) {
    metrics_->Increment(kRejected, {{"reason", "queue_full"}});
    Finish(reactor, "RegisterKeyframe", start,
           ResourceExhaustedError("the request queue is full: retry later"));
  }
  return reactor;
}

grpc::ServerUnaryReactor* LocalizationService::UnregisterKeyframe(
    grpc::CallbackServerContext* context, const v1::UnregisterKeyframeRequest* request,
    v1::UnregisterKeyframeResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const Clock::time_point start = Clock::now();
  Status s = auth_.Check(*context);
  if (s.ok()) s = CheckKeyframeIdSyntax(request->keyframe_id(), "keyframe_id");
  if (s.ok()) response->set_removed(cache_.Erase(request->keyframe_id()));
  Finish(reactor, "UnregisterKeyframe", start, s);
  return reactor;
}

grpc::ServerUnaryReactor* LocalizationService::GetModelInfo(grpc::CallbackServerContext* context,
                                                            const v1::GetModelInfoRequest*,
                                                            v1::ModelInfo* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const Clock::time_point start = Clock::now();
  Status s = auth_.Check(*context);
  std::shared_ptr<const LoadedModel> model = models_->Current();
  if (s.ok() && !model) s = UnavailableError("no model loaded yet (health is NOT_SERVING)");
  if (s.ok()) {
    response->set_method(std::string(model->localizer->method()));
    response->set_model_version(model->localizer->model_version());
    response->set_size_multiple(model->localizer->size_multiple());
    response->set_max_image_width(options_.limits.max_width);
    response->set_max_image_height(options_.limits.max_height);
    response->set_max_image_bytes(options_.limits.max_image_bytes);
    response->set_max_message_bytes(options_.limits.MaxMessageBytes());
    response->set_max_keyframes(cache_.max_entries());
    response->set_max_keyframe_bytes(cache_.max_bytes());
    response->set_cached_keyframes(cache_.size());
    response->set_cached_keyframe_bytes(cache_.bytes());
    response->set_workers(queue_.workers());
    response->set_queue_capacity(queue_.capacity());
  }
  Finish(reactor, "GetModelInfo", start, s);
  return reactor;
}

Status LocalizationService::Reload(const LocalizerSpec& spec) {
  std::shared_ptr<const LoadedModel> before = models_->Current();
  const auto t0 = Clock::now();
  Status s = models_->Load(spec);
  if (!s.ok()) {
    metrics_->Increment(kLoads, {{"result", "refused"}});
    spdlog::error("model load refused ({}{}): {}; {}", spec.method,
                  spec.checkpoint.empty() ? "" : " from " + spec.checkpoint, s.ToString(),
                  before ? "still serving " + before->localizer->model_version()
                         : std::string("no model loaded"));
    return s;
  }
  std::shared_ptr<const LoadedModel> now = models_->Current();
  metrics_->Increment(kLoads, {{"result", "ok"}});
  metrics_->Clear(kModelInfo);
  metrics_->Set(kModelInfo,
                {{"method", std::string(now->localizer->method())},
                 {"model_version", now->localizer->model_version()}},
                1);
  if (options_.on_load) options_.on_load(*now);
  spdlog::info("serving {} (loaded in {:.0f} ms{})", now->localizer->model_version(),
               MsBetween(t0, Clock::now()),
               before ? ", replacing " + before->localizer->model_version() : std::string());
  return Status::Ok();
}

grpc::ServerUnaryReactor* LocalizationService::ReloadModel(grpc::CallbackServerContext* context,
                                                           const v1::ReloadModelRequest* request,
                                                           v1::ReloadModelResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const Clock::time_point start = Clock::now();
  Status s = admin_.enabled()
                 ? admin_.Check(*context)
                 : PermissionDeniedError(
                       "ReloadModel is disabled on a server without --admin-token-file (send "
                       "SIGHUP to reload --checkpoint instead)");
  if (!s.ok()) {
    Finish(reactor, "ReloadModel", start, s);
    return reactor;
  }
  std::shared_ptr<const LoadedModel> current = models_->Current();
  LocalizerSpec spec = current ? current->spec : LocalizerSpec{};
  if (!request->method().empty()) spec.method = request->method();
  if (spec.method.empty()) {
    Finish(reactor, "ReloadModel", start,
           InvalidArgumentError("method: required (no model is loaded to take it from)"));
    return reactor;
  }
  // A client-named file is read only from the operator's model directory, and only a
  // regular file of bounded size: never /etc/shadow, a FIFO or /dev/zero.
  if (!request->checkpoint().empty()) {
    Status confined =
        options_.model_dir.empty()
            ? PermissionDeniedError(
                  "checkpoint: this server reads no checkpoint a request names (start it with "
                  "--model-dir to allow ReloadModel to load from that directory)")
            : CheckConfinedFile(request->checkpoint(), options_.model_dir,
                                options_.max_checkpoint_bytes, "checkpoint");
    if (!confined.ok()) {
      metrics_->Increment(kLoads, {{"result", "refused"}});
      spdlog::warn("ReloadModel refused: {}", confined.ToString());
      Finish(reactor, "ReloadModel", start, confined);
      return reactor;
    }
    spec.checkpoint = request->checkpoint();
  }
  if (reloading_.exchange(true)) {
    Finish(reactor, "ReloadModel", start,
           AbortedError("another ReloadModel is loading a model; retry when it has finished"));
    return reactor;
  }
  // Loading may take seconds: not on gRPC's callback thread. One reload runs at a time, so
  // the earlier reloads' threads are done (or finishing their answer): joined here, not kept
  // with their stacks until shutdown.
  std::lock_guard<std::mutex> lock(admin_mu_);
  for (std::thread& t : admin_threads_) t.join();
  admin_threads_.clear();
  admin_threads_.emplace_back([this, spec, response, reactor, start,
                               previous = current ? current->localizer->model_version() : ""] {
    Status r = Reload(spec);
    if (r.ok()) {
      response->set_model_version(models_->Current()->localizer->model_version());
      response->set_previous_model_version(previous);
    }
    reloading_ = false;
    Finish(reactor, "ReloadModel", start, r);
  });
  return reactor;
}

}  // namespace noctua
