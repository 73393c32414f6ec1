// The process shell shared by noctua-coordinator and noctua-localizer: one gRPC server with
// grpc.health.v1 and server reflection, bound to --listen (port 0 picks a free port, which
// is logged and optionally written to --port-file), stopped gracefully on SIGTERM/SIGINT.
// With --health-listen, a second, plaintext server on its own port answers grpc.health.v1
// only (the same statuses): what Kubernetes' gRPC probes need when the main port asks for
// client certificates (mutual TLS), which a kubelet cannot present.
// Thread-safety: a ServerShell is driven by main()'s thread; the gRPC server it owns runs
// its own threads.
#ifndef NOCTUA_SERVER_GRPC_SERVER_H_
#define NOCTUA_SERVER_GRPC_SERVER_H_

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>

#include "core/util/status.h"

namespace noctua {

struct ServerFlags {
  std::string listen = "127.0.0.1:0";
  std::string port_file;         // written with the bound port once listening
  int max_message_mb = 64;       // receive limit for one message
  double shutdown_grace_s = 10;  // in-flight calls get this long after SIGTERM
  std::string health_listen;     // empty: health only on the main port
  std::string health_port_file;  // written with the health port once listening
};

void AddServerFlags(CLI::App* app, ServerFlags* flags);

class ServerShell {
 public:
  // Blocks SIGTERM and SIGINT in the calling thread, so threads started afterwards (gRPC's)
  // inherit the mask and the signals reach WaitForShutdownSignal. Call first in main().
  static void BlockShutdownSignals();

  explicit ServerShell(ServerFlags flags) : flags_(std::move(flags)) {}

  // `services` are not owned and must outlive the shell. `credentials`: null for plaintext
  // (the default), or e.g. grpc::SslServerCredentials for TLS.
  Status Start(const std::vector<grpc::Service*>& services,
               std::shared_ptr<grpc::ServerCredentials> credentials = nullptr);
  int port() const { return port_; }
  int health_port() const { return health_port_; }  // 0 without --health-listen
  grpc::Server* server() { return server_.get(); }

  // Sets the overall health status ("" service) and the named services' statuses.
  void SetServing(bool serving, const std::vector<std::string>& service_names = {});

  // Blocks until SIGTERM or SIGINT arrives, then runs `before_shutdown` (if set: e.g. to
  // wake long-polling handlers) and shuts down with the grace period.
  void WaitForShutdownSignal(const std::function<void()>& before_shutdown = {});
  void Shutdown();

 private:
  ServerFlags flags_;
  Status StartHealthServer();

  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<grpc::Server> health_server_;  // --health-listen: grpc.health.v1 alone
  int port_ = 0;
  int health_port_ = 0;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_GRPC_SERVER_H_
