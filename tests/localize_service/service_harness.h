// An in-process noctua.v1.Localization server on port 0 for the service tests, serving a real
// core Localizer (CreateLocalizer) behind a Gate the tests can close to hold requests inside
// Prepare (to fill the queue, let deadlines pass, reload under a running request).
#ifndef NOCTUA_TESTS_LOCALIZE_SERVICE_SERVICE_HARNESS_H_
#define NOCTUA_TESTS_LOCALIZE_SERVICE_SERVICE_HARNESS_H_

#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>

#include <grpcpp/grpcpp.h>

#include "core/config/config.h"
#include "core/localize/localizer.h"
#include "noctua/v1/localization.grpc.pb.h"
#include "server/localizer/localization_service.h"

namespace noctua::testing {

// Requests that reach Gate::Pass wait there while the gate is closed.
class Gate {
 public:
  void Close();
  void Open();
  void Pass();
  // Waits until `n` calls have reached Pass in total; false after `timeout_s`.
  bool WaitForArrivals(int n, double timeout_s);
  int arrivals() const;

 private:
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool open_ = true;
  int arrivals_ = 0;
};

// A real localizer whose target Prepare passes the gate first, counting the calls.
class GatedLocalizer final : public Localizer {
 public:
  GatedLocalizer(std::unique_ptr<Localizer> inner, std::shared_ptr<Gate> gate)
      : inner_(std::move(inner)), gate_(std::move(gate)) {}
  std::string_view method() const override { return inner_->method(); }
  const std::string& model_version() const override { return inner_->model_version(); }
  int size_multiple() const override { return inner_->size_multiple(); }
  StatusOr<std::shared_ptr<const PreparedFrame>> Prepare(const StereoFrame& frame,
                                                         FrameRole role) const override;
  StatusOr<LocalizationResult> Match(const PreparedFrame& source, const PreparedFrame& target,
                                     const RansacOptions& ransac) const override {
    return inner_->Match(source, target, ransac);
  }
  std::vector<StatusOr<LocalizationResult>> MatchBatch(const std::vector<PairRef>& pairs,
                                                       const RansacOptions& ransac) const override {
    return inner_->MatchBatch(pairs, ransac);
  }

 private:
  std::unique_ptr<Localizer> inner_;
  std::shared_ptr<Gate> gate_;
};

// The config of the test rig (128 x 96, disparities up to 32 px, RANSAC threshold 0.3 m).
NoctuaConfig TestConfig();

class ServiceHarness {
 public:
  // Starts serving `method` (a classical one needs no checkpoint). `token`: the localize
  // role's, `admin_token` ReloadModel's (empty: none; without an admin token ReloadModel is
  // refused). `batching` as ModelHolder takes it (max_batch 1: off).
  explicit ServiceHarness(LocalizationServiceOptions options = DefaultOptions(),
                          const std::string& token = "", const std::string& method = "sift",
                          MatchBatcherOptions batching = {1, 0},
                          const std::string& admin_token = "");
  ~ServiceHarness();

  static LocalizationServiceOptions DefaultOptions();

  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  v1::Localization::Stub& stub() { return *stub_; }
  Gate& gate() { return *gate_; }
  MetricsRegistry& metrics() { return metrics_; }
  ModelHolder& models() { return models_; }
  LocalizationService& service() { return *service_; }

  // One call with a deadline of `timeout_s` and, if given, the token.
  grpc::Status LocalizePair(const v1::LocalizePairRequest& request,
                            v1::LocalizePairResponse* response, double timeout_s = 60,
                            const std::string& token = "");
  grpc::Status RegisterKeyframe(const v1::StereoPair& pair, v1::RegisterKeyframeResponse* response,
                                const std::string& token = "");

 private:
  std::shared_ptr<Gate> gate_ = std::make_shared<Gate>();
  MetricsRegistry metrics_;
  ModelHolder models_;
  std::unique_ptr<LocalizationService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::Localization::Stub> stub_;
  int port_ = 0;
};

}  // namespace noctua::testing

#endif  // NOCTUA_TESTS_LOCALIZE_SERVICE_SERVICE_HARNESS_H_
