// RemoteLocalizer: the core Localizer interface (core/localize/localizer.h) served by a
// noctua-localizer over gRPC, so that anything written against a Localizer (`noctua eval`,
// benchmarks) runs through the service by swapping the object.
//
//   Prepare(frame, kSource)  registers the pair as a keyframe (RegisterKeyframe) when
//                            register_sources is on, else keeps the pixels;
//   Prepare(frame, kTarget)  keeps the pixels (nothing to send yet);
//   Match(source, target)    one LocalizePair call (images as raw pixels, every RANSAC field
//                            sent, so the server uses exactly the caller's options). A keyframe
//                            the server has evicted meanwhile is registered again, once.
// method(), model_version() and size_multiple() are what the server reported on Connect; each
// result carries the model version that actually answered.
// Thread-safety: every method may be called concurrently (gRPC stubs are thread-safe).
#ifndef NOCTUA_CLIENT_REMOTE_LOCALIZER_H_
#define NOCTUA_CLIENT_REMOTE_LOCALIZER_H_

#include <memory>
#include <string>

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>

#include "core/localize/localizer.h"
#include "core/util/status.h"
#include "noctua/v1/localization.grpc.pb.h"
#include "rpc/tls.h"

namespace noctua {

// How to reach a localizer.
struct RpcClientOptions {
  std::string server = "127.0.0.1:50052";  // host:port
  std::string token;                      // sent as "authorization: Bearer <token>" if set
  ClientTls tls;                          // plaintext unless tls.enabled (rpc/tls.h)
  double timeout_s = 120;                 // deadline of each call
};

// A channel to options.server (TLS or plaintext) with a receive limit that fits the largest
// response (64 MiB).
std::shared_ptr<grpc::Channel> CreateLocalizerChannel(const RpcClientOptions& options);
// Sets the deadline and the token on a call's context.
void PrepareClientContext(const RpcClientOptions& options, grpc::ClientContext* context);

struct RemoteLocalizerOptions {
  RpcClientOptions rpc;
  bool register_sources = true;  // Prepare(kSource) registers a keyframe on the server
  bool include_matches = false;  // ask for the matched pixels (LocalizationResult diagnostics)
  // Connect waits up to this long for a server that is starting or still loading its model
  // (UNAVAILABLE); 0: fail at once.
  double wait_for_serving_s = 0;
};

class RemoteLocalizer final : public Localizer {
 public:
  // Connects and asks the server what it serves (GetModelInfo). UNAVAILABLE when unreachable,
  // the server's status otherwise.
  static StatusOr<std::unique_ptr<RemoteLocalizer>> Connect(const RemoteLocalizerOptions& options);

  std::string_view method() const override { return method_; }
  const std::string& model_version() const override { return model_version_; }
  int size_multiple() const override { return size_multiple_; }

  StatusOr<std::shared_ptr<const PreparedFrame>> Prepare(const StereoFrame& frame,
                                                         FrameRole role) const override;
  StatusOr<LocalizationResult> Match(const PreparedFrame& source, const PreparedFrame& target,
                                     const RansacOptions& ransac) const override;

  v1::Localization::Stub& stub() const { return *stub_; }
  const RemoteLocalizerOptions& options() const { return options_; }

 private:
  RemoteLocalizer(RemoteLocalizerOptions options, std::shared_ptr<grpc::Channel> channel);
  StatusOr<std::string> RegisterKeyframe(const StereoFrame& frame) const;

  RemoteLocalizerOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Localization::Stub> stub_;
  std::string method_;
  std::string model_version_;
  int size_multiple_ = 1;
};

}  // namespace noctua

#endif  // NOCTUA_CLIENT_REMOTE_LOCALIZER_H_
