#include "client/remote_localizer.h"

#include <chrono>
#include <thread>

#include <fmt/format.h>

#include "proto/convert/localization_convert.h"
#include "proto/convert/status_convert.h"
#include "rpc/token.h"

namespace noctua {
namespace {

// What the client keeps of a prepared frame: the pixels, and the keyframe id once registered.
class RemoteFrame final : public PreparedFrame {
 public:
  RemoteFrame(FrameRole role, std::shared_ptr<const StereoFrame> frame, std::string keyframe_id)
      : role_(role), frame_(std::move(frame)), keyframe_id_(std::move(keyframe_id)) {}
  FrameRole role() const override { return role_; }
  int width() const override { return frame_->left.width(); }
  int height() const override { return frame_->left.height(); }
  size_t memory_bytes() const override {
    return frame_->left.size_bytes() + frame_->right.size_bytes() + sizeof(*this);
  }
  const StereoFrame& frame() const { return *frame_; }
  const std::string& keyframe_id() const { return keyframe_id_; }

 private:
  FrameRole role_;
  std::shared_ptr<const StereoFrame> frame_;
  std::string keyframe_id_;
};

Status RpcStatus(const grpc::Status& s, std::string_view rpc, const std::string& server) {
  return FromGrpcStatus(s).WithContext(fmt::format("{} {}", rpc, server));
}

}  // namespace

std::shared_ptr<grpc::Channel> CreateLocalizerChannel(const RpcClientOptions& options) {
  return MakeChannel(options.server, options.tls);
}

void PrepareClientContext(const RpcClientOptions& options, grpc::ClientContext* context) {
  context->set_deadline(std::chrono::system_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(options.timeout_s * 1e3)));
  AddToken(context, options.token);
}

RemoteLocalizer::RemoteLocalizer(RemoteLocalizerOptions options,
                                 std::shared_ptr<grpc::Channel> channel)
    : options_(std::move(options)),
      channel_(std::move(channel)),
      stub_(v1::Localization::NewStub(channel_)) {}

StatusOr<std::unique_ptr<RemoteLocalizer>> RemoteLocalizer::Connect(
    const RemoteLocalizerOptions& options) {
  std::unique_ptr<RemoteLocalizer> remote(
      new RemoteLocalizer(options, CreateLocalizerChannel(options.rpc)));
  // A localizer listens before its model has loaded (UNAVAILABLE until then): poll until it
  // answers, the wait is over, or it fails another way.
  const auto give_up = std::chrono::steady_clock::now() +
                       std::chrono::duration<double>(std::max(0.0, options.wait_for_serving_s));
  v1::ModelInfo info;
  while (true) {
    grpc::ClientContext context;
    PrepareClientContext(options.rpc, &context);
    if (options.wait_for_serving_s > 0) context.set_wait_for_ready(true);
    grpc::Status s = remote->stub_->GetModelInfo(&context, v1::GetModelInfoRequest(), &info);
    if (s.ok()) break;
    if (s.error_code() != grpc::StatusCode::UNAVAILABLE &&
        s.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED) {
      return RpcStatus(s, "GetModelInfo", options.rpc.server);
    }
    if (std::chrono::steady_clock::now() >= give_up) {
      return RpcStatus(s, "GetModelInfo", options.rpc.server);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  remote->method_ = info.method();
  remote->model_version_ = info.model_version();
  remote->size_multiple_ = std::max(1, info.size_multiple());
  return remote;
}

StatusOr<std::string> RemoteLocalizer::RegisterKeyframe(const StereoFrame& frame) const {
  v1::RegisterKeyframeRequest request;
  EncodeStereoPairRaw(frame, request.mutable_keyframe());
  v1::RegisterKeyframeResponse response;
  grpc::ClientContext context;
  PrepareClientContext(options_.rpc, &context);
  grpc::Status s = stub_->RegisterKeyframe(&context, request, &response);
  if (!s.ok()) return RpcStatus(s, "RegisterKeyframe", options_.rpc.server);
  return response.keyframe_id();
}

StatusOr<std::shared_ptr<const PreparedFrame>> RemoteLocalizer::Prepare(const StereoFrame& frame,
                                                                       FrameRole role) const {
  const char* field = role == FrameRole::kSource ? "source" : "target";
  // The checks the server would make anyway, before anything is sent.
  if (frame.left.empty() || frame.right.empty()) {
    return InvalidArgumentError(fmt::format("{}: empty image", field));
  }
  if (frame.left.width() != frame.right.width() || frame.left.height() != frame.right.height()) {
    return InvalidArgumentError(fmt::format("{}: left and right differ in size", field));
  }
  if (frame.left.width() % size_multiple_ != 0 || frame.left.height() % size_multiple_ != 0) {
    return InvalidArgumentError(fmt::format("{}.left: {} x {} is not a multiple of {}", field,
                                            frame.left.width(), frame.left.height(),
                                            size_multiple_));
  }
  NOCTUA_RETURN_IF_ERROR(frame.calibration.Validate().WithContext(field));
  auto copy = std::make_shared<const StereoFrame>(frame);
  std::string id;
  if (role == FrameRole::kSource && options_.register_sources) {
    NOCTUA_ASSIGN_OR_RETURN(id, RegisterKeyframe(*copy));
  }
  return std::shared_ptr<const PreparedFrame>(
      std::make_shared<RemoteFrame>(role, std::move(copy), std::move(id)));
}

StatusOr<LocalizationResult> RemoteLocalizer::Match(const PreparedFrame& source,
                                                    const PreparedFrame& target,
                                                    const RansacOptions& ransac) const {
  const auto* s = dynamic_cast<const RemoteFrame*>(&source);
  const auto* t = dynamic_cast<const RemoteFrame*>(&target);
  if (s == nullptr || t == nullptr) {
    return InvalidArgumentError("remote: frames were prepared by another localizer");
  }
  if (s->role() != FrameRole::kSource || t->role() != FrameRole::kTarget) {
    return InvalidArgumentError("frames passed with the wrong roles (source, target)");
  }
  NOCTUA_RETURN_IF_ERROR(ransac.Validate());
  v1::LocalizePairRequest request;
  EncodeStereoPairRaw(t->frame(), request.mutable_target());
  EncodeRansacOptions(ransac, request.mutable_ransac());
  request.set_include_matches(options_.include_matches);
  std::string keyframe_id = s->keyframe_id();
  for (int attempt = 0;; ++attempt) {
    if (keyframe_id.empty()) {
      EncodeStereoPairRaw(s->frame(), request.mutable_source());
    } else {
      request.set_source_keyframe_id(keyframe_id);
    }
    v1::LocalizePairResponse response;
    grpc::ClientContext context;
    PrepareClientContext(options_.rpc, &context);
    grpc::Status st = stub_->LocalizePair(&context, request, &response);
    // An evicted keyframe: register it again and retry once.
    if (!st.ok() && !keyframe_id.empty() && attempt == 0 &&
        st.error_code() == grpc::StatusCode::INVALID_ARGUMENT &&
        st.error_message().rfind("source_keyframe_id: unknown keyframe", 0) == 0) {
      NOCTUA_ASSIGN_OR_RETURN(keyframe_id, RegisterKeyframe(s->frame()));
      continue;
    }
    if (!st.ok()) return RpcStatus(st, "LocalizePair", options_.rpc.server);
    StatusOr<LocalizationResult> result = DecodeLocalizeResponse(response);
    if (!result.ok()) return result.status().WithContext("LocalizePair response");
    return result;
  }
}

}  // namespace noctua
