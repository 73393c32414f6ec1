#include "tests/localize_service/service_harness.h"

#include <chrono>

#include <gtest/gtest.h>

namespace noctua::testing {

void Gate::Close() {
  std::lock_guard<std::mutex> lock(mu_);
  open_ = false;
}

void Gate::Open() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    open_ = true;
  }
  cv_.notify_all();
}

void Gate::Pass() {
  std::unique_lock<std::mutex> lock(mu_);
  ++arrivals_;
  cv_.notify_all();
  cv_.wait(lock, [this] { return open_; });
}

bool Gate::WaitForArrivals(int n, double timeout_s) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_for(lock, std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1e3)),
                      [&] { return arrivals_ >= n; });
}

int Gate::arrivals() const {
  std::lock_guard<std::mutex> lock(mu_);
  return arrivals_;
}

StatusOr<std::shared_ptr<const PreparedFrame>> GatedLocalizer::Prepare(const StereoFrame& frame,
                                                                      FrameRole role) const {
  if (role == FrameRole::kTarget) gate_->Pass();
  return inner_->Prepare(frame, role);
}

NoctuaConfig TestConfig() {
  NoctuaConfig config;
  config.features.classical.sgbm.num_disparities = 32;
  config.ransac.inlier_threshold = 0.3;
  return config;
}

LocalizationServiceOptions ServiceHarness::DefaultOptions() {
  LocalizationServiceOptions o;
  o.workers = 2;
  o.queue_capacity = 16;
  o.ransac = TestConfig().ransac;
  o.limits.max_width = 1024;
  o.limits.max_height = 1024;
  o.limits.max_image_bytes = 1 << 20;
  return o;
}

ServiceHarness::ServiceHarness(LocalizationServiceOptions options, const std::string& token,
                               const std::string& method, MatchBatcherOptions batching,
                               const std::string& admin_token)
    : models_([gate = gate_](const LocalizerSpec& spec) -> StatusOr<std::unique_ptr<Localizer>> {
        NOCTUA_ASSIGN_OR_RETURN(std::unique_ptr<Localizer> inner,
                                CreateLocalizer(spec, TestConfig()));
        return std::unique_ptr<Localizer>(std::make_unique<GatedLocalizer>(std::move(inner), gate));
      }, batching) {
  const int64_t max_message = options.limits.MaxMessageBytes();
  LocalizerAuth auth;
  if (!token.empty()) auth.localize = TokenChecker(token, "localize");
  if (!admin_token.empty()) {
    auth.admin = TokenChecker(admin_token, "admin");
    auth.admin.RecogniseOtherRole(token, "localize");
    auth.localize.RecogniseOtherRole(admin_token, "admin");
  }
  service_ = std::make_unique<LocalizationService>(std::move(options), &models_, std::move(auth),
                                                   &metrics_);
  if (!method.empty()) {
    LocalizerSpec spec;
    spec.method = method;
    Status s = service_->Reload(spec);
    EXPECT_TRUE(s.ok()) << s;
  }
  grpc::ServerBuilder builder;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
  builder.SetMaxReceiveMessageSize(static_cast<int>(max_message));
  builder.RegisterService(service_.get());
  server_ = builder.BuildAndStart();
  EXPECT_NE(port_, 0);
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  stub_ = v1::Localization::NewStub(
      grpc::CreateCustomChannel(address(), grpc::InsecureChannelCredentials(), args));
}

ServiceHarness::~ServiceHarness() {
  gate_->Open();
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(10));
  server_->Wait();
  service_->Shutdown();
}

grpc::Status ServiceHarness::LocalizePair(const v1::LocalizePairRequest& request,
                                          v1::LocalizePairResponse* response, double timeout_s,
                                          const std::string& token) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1e3)));
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  return stub_->LocalizePair(&context, request, response);
}

grpc::Status ServiceHarness::RegisterKeyframe(const v1::StereoPair& pair,
                                              v1::RegisterKeyframeResponse* response,
                                              const std::string& token) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  v1::RegisterKeyframeRequest request;
  *request.mutable_keyframe() = pair;
  return stub_->RegisterKeyframe(&context, request, response);
}

}  // namespace noctua::testing
