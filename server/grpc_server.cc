#include "server/grpc_server.h"

#include <signal.h>

#include <fmt/format.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include "core/util/files.h"

namespace noctua {

void AddServerFlags(CLI::App* app, ServerFlags* f) {
  app->add_option("--listen", f->listen, "Address to serve on (host:port; port 0 = any free port)")
      ->capture_default_str();
  app->add_option("--port-file", f->port_file,
                  "Write the bound port to this file once listening (for scripts and tests)");
  app->add_option("--max-message-mb", f->max_message_mb, "Largest request message accepted (MiB)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app->add_option("--shutdown-grace", f->shutdown_grace_s,
                  "Seconds in-flight calls may take after SIGTERM")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app->add_option("--health-listen", f->health_listen,
                  "Also serve grpc.health.v1, and nothing else, in plaintext on this address "
                  "(host:port): for probes that cannot present a client certificate");
  app->add_option("--health-port-file", f->health_port_file,
                  "Write the bound health port to this file once listening")
      ->needs("--health-listen");
}

void ServerShell::BlockShutdownSignals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

Status ServerShell::Start(const std::vector<grpc::Service*>& services,
                          std::shared_ptr<grpc::ServerCredentials> credentials) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(flags_.listen,
                           credentials ? credentials : grpc::InsecureServerCredentials(), &port_);
  builder.SetMaxReceiveMessageSize(flags_.max_message_mb * 1024 * 1024);
  for (grpc::Service* s : services) builder.RegisterService(s);
  server_ = builder.BuildAndStart();
  if (!server_ || port_ == 0) {
    return UnavailableError(fmt::format("--listen {}: could not bind", flags_.listen));
  }
  spdlog::info("listening on {} (port {})", flags_.listen, port_);
  if (!flags_.health_listen.empty()) NOCTUA_RETURN_IF_ERROR(StartHealthServer());
  if (!flags_.port_file.empty()) {
    NOCTUA_RETURN_IF_ERROR(WriteFileAtomic(flags_.port_file, std::to_string(port_) + "\n")
                               .WithContext("--port-file"));
  }
  return Status::Ok();
}

// No service is registered: the builder adds the default health service (enabled in Start)
// and the reflection plugin, which lists just those two. Plaintext on purpose; it tells a
// caller only whether the process serves.
Status ServerShell::StartHealthServer() {
  grpc::ServerBuilder builder;
  builder.AddListeningPort(flags_.health_listen, grpc::InsecureServerCredentials(),
                           &health_port_);
  builder.SetMaxReceiveMessageSize(64 * 1024);  // a HealthCheckRequest is a service name
  health_server_ = builder.BuildAndStart();
  if (!health_server_ || health_port_ == 0) {
    health_server_.reset();
    return UnavailableError(fmt::format("--health-listen {}: could not bind", flags_.health_listen));
  }
  spdlog::info("health checks in plaintext on {} (port {})", flags_.health_listen, health_port_);
  if (!flags_.health_port_file.empty()) {
    NOCTUA_RETURN_IF_ERROR(
        WriteFileAtomic(flags_.health_port_file, std::to_string(health_port_) + "\n")
            .WithContext("--health-port-file"));
  }
  return Status::Ok();
}

void ServerShell::SetServing(bool serving, const std::vector<std::string>& service_names) {
  for (grpc::Server* server : {server_.get(), health_server_.get()}) {
    grpc::HealthCheckServiceInterface* health = server ? server->GetHealthCheckService() : nullptr;
    if (!health) continue;
    health->SetServingStatus(serving);
    for (const std::string& name : service_names) health->SetServingStatus(name, serving);
  }
}

void ServerShell::WaitForShutdownSignal(const std::function<void()>& before_shutdown) {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  int sig = 0;
  sigwait(&set, &sig);
  spdlog::info("received {}, shutting down (grace {} s)", sig == SIGTERM ? "SIGTERM" : "SIGINT",
               flags_.shutdown_grace_s);
  if (before_shutdown) before_shutdown();
  Shutdown();
}

void ServerShell::Shutdown() {
  if (!server_) return;
  SetServing(false);
  server_->Shutdown(std::chrono::system_clock::now() +
                    std::chrono::milliseconds(static_cast<int64_t>(flags_.shutdown_grace_s * 1e3)));
  server_->Wait();
  server_.reset();
  // Last, so that probes see NOT_SERVING while the main port drains.
  if (health_server_) {
    health_server_->Shutdown(std::chrono::system_clock::now());
    health_server_->Wait();
    health_server_.reset();
  }
}

}  // namespace noctua
