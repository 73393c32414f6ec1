// noctua-localizer: the LocalizePair service (docs/localization.md). Health reports
// NOT_SERVING until a model is loaded (--method at startup, or ReloadModel later); SIGHUP
// reloads the checkpoint (a broken one is refused and the old model keeps serving); SIGTERM
// or SIGINT stops accepting calls and lets those in flight finish within --shutdown-grace, after
// which gRPC cancels them and their work stops at the pipeline's next check.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <thread>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <grpcpp/security/server_credentials.h>
#include <spdlog/spdlog.h>

#include "core/config/command_line.h"
#include "core/localize/localizer.h"
#include "core/util/files.h"
#include "rpc/tls.h"
#include "rpc/token.h"
#include "server/grpc_server.h"
#include "server/localizer/localization_service.h"
#include "server/localizer/metrics.h"
#include "server/localizer/metrics_http.h"
#include "server/localizer/model_holder.h"

namespace noctua {
namespace {

struct LocalizerFlags {
  std::string method;
  std::string checkpoint;
  std::string model_dir;
  double max_checkpoint_mb = 4096;
  double max_request_seconds = 60;
  std::string device = "cpu";
  int workers = 2;
  int queue_size = 32;
  int max_batch = 64;
  int max_keyframes = 256;
  double max_keyframe_mb = 512;
  int max_image_width = 4096;
  int max_image_height = 4096;
  double max_image_mb = 8;
  int max_ransac_iterations = 10000;
  int metrics_port = -1;
  std::string metrics_address = "127.0.0.1";
  std::string metrics_port_file;
  TlsFlags tls;  // --tls-cert, --tls-key
  std::string token_file;
  std::string admin_token_file;
};

void AddLocalizerFlags(CLI::App* app, LocalizerFlags* f) {
  app->add_option("--method", f->method,
                  "Method to serve at startup (a registry name: joint, featnet, sift, ...); "
                  "empty: no model until ReloadModel")
      ->capture_default_str();
  app->add_option("--checkpoint", f->checkpoint,
                  "Model checkpoint to serve (not needed by the classical and pretrained "
                  "methods); SIGHUP reloads it from this path");
  app->add_option("--model-dir", f->model_dir,
                  "ReloadModel may load checkpoints from this directory only (regular files); "
                  "empty: it may switch methods but not read a file a request names");
  app->add_option("--max-checkpoint-mb", f->max_checkpoint_mb,
                  "Largest checkpoint ReloadModel reads, MiB")
      ->capture_default_str();
  app->add_option("--device", f->device, "Device for the networks (cpu, cuda, cuda:N)")
      ->capture_default_str();
  app->add_option("--workers", f->workers, "Threads computing requests")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  app->add_option("--queue-size", f->queue_size,
                  "Requests that may wait for a worker; more get RESOURCE_EXHAUSTED")
      ->capture_default_str()
      ->check(CLI::Range(0, 100000));
  app->add_option("--max-batch", f->max_batch, "Requests in one LocalizeBatch call")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  app->add_option("--max-keyframes", f->max_keyframes, "Keyframe cache capacity (keyframes)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  app->add_option("--max-keyframe-mb", f->max_keyframe_mb,
                  "Keyframe cache capacity (MiB of images and prepared state)")
      ->capture_default_str()
      ->check(CLI::Range(1.0, 1048576.0));
  app->add_option("--max-image-width", f->max_image_width, "Widest image accepted (pixels)")
      ->capture_default_str()
      ->check(CLI::Range(1, kMaxImageDimension));
  app->add_option("--max-image-height", f->max_image_height, "Tallest image accepted (pixels)")
      ->capture_default_str()
      ->check(CLI::Range(1, kMaxImageDimension));
  app->add_option("--max-image-mb", f->max_image_mb,
                  "Largest image accepted (MiB, encoded bytes or raw pixels); the gRPC receive "
                  "limit is four such images plus 1 MiB")
      ->capture_default_str()
      ->check(CLI::Range(0.001, 256.0));
  app->add_option("--max-request-seconds", f->max_request_seconds,
                  "The most wall time one request may compute, whatever deadline its client "
                  "sets; past it the request ends DEADLINE_EXCEEDED and its worker is free "
                  "(0: no bound)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 86400.0));
  app->add_option("--max-ransac-iterations", f->max_ransac_iterations,
                  "Largest ransac.iterations / max_iterations a request may ask for")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000000));
  app->add_option("--metrics-port", f->metrics_port,
                  "Serve Prometheus metrics over HTTP on this port (GET /metrics; 0: any free "
                  "port; -1: off)")
      ->capture_default_str()
      ->check(CLI::Range(-1, 65535));
  app->add_option("--metrics-address", f->metrics_address, "IPv4 address of the metrics endpoint")
      ->capture_default_str();
  app->add_option("--metrics-port-file", f->metrics_port_file,
                  "Write the bound metrics port to this file (for scripts and tests)");
  AddServerTlsFlags(app, &f->tls);
  app->add_option("--token-file", f->token_file,
                  "File holding the robots' token; every localization, keyframe and model-info "
                  "call must then send 'authorization: Bearer <token>' (UNAUTHENTICATED "
                  "otherwise)");
  app->add_option("--admin-token-file", f->admin_token_file,
                  "File holding the admin token, the only one ReloadModel takes (disabled "
                  "without it; SIGHUP reloads --checkpoint); must differ from --token-file's");
}

// TLS credentials, or null for plaintext (ServerShell's convention).
StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeCredentials(const LocalizerFlags& f) {
  if (f.tls.cert.empty() && f.tls.key.empty()) return std::shared_ptr<grpc::ServerCredentials>();
  return MakeServerCredentials(f.tls);
}

// SIGHUP: reload the served spec (its checkpoint re-read from the same path). A handler, not
// sigwait: threads that libraries start before main() do not carry our signal mask, so a
// blocked-and-waited SIGHUP could still reach one of them and take its default action
// (termination). The handler only writes a byte to a pipe (async-signal-safe); a thread of
// ours does the reload.
int g_sighup_pipe[2] = {-1, -1};

void OnSighup(int) {
  const char byte = 1;
  [[maybe_unused]] ssize_t n = ::write(g_sighup_pipe[1], &byte, 1);
}

Status InstallSighupHandler() {
  if (::pipe2(g_sighup_pipe, O_CLOEXEC | O_NONBLOCK) != 0) {
    return InternalError(fmt::format("SIGHUP pipe: {}", std::strerror(errno)));
  }
  struct sigaction action {};
  action.sa_handler = OnSighup;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  if (::sigaction(SIGHUP, &action, nullptr) != 0) {
    return InternalError(fmt::format("sigaction(SIGHUP): {}", std::strerror(errno)));
  }
  return Status::Ok();
}

class ReloadOnSighup {
 public:
  ReloadOnSighup(LocalizationService* service, ModelHolder* models, LocalizerSpec startup_spec)
      : thread_([this, service, models, startup_spec] {
          while (!stop_.load()) {
            pollfd fd{g_sighup_pipe[0], POLLIN, 0};
            if (::poll(&fd, 1, 200) <= 0) continue;
            char buf[64];
            while (::read(g_sighup_pipe[0], buf, sizeof(buf)) > 0) {
            }
            std::shared_ptr<const LoadedModel> current = models->Current();
            LocalizerSpec spec = current ? current->spec : startup_spec;
            if (spec.method.empty()) {
              spdlog::warn("SIGHUP: no model to reload (start with --method)");
              continue;
            }
            spdlog::info("SIGHUP: reloading {}{}", spec.method,
                         spec.checkpoint.empty() ? "" : " from " + spec.checkpoint);
            (void)service->Reload(spec);  // logged and counted there
          }
        }) {}
  ~ReloadOnSighup() {
    stop_.store(true);
    thread_.join();
  }

 private:
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

int Main(int argc, char** argv) {
  // Before any thread starts: TERM/INT go to the shutdown wait below, HUP to the handler.
  ServerShell::BlockShutdownSignals();
  if (Status s = InstallSighupHandler(); !s.ok()) return ReportFatal("noctua-localizer", s);

  CLI::App app{"noctua-localizer: the LocalizePair localization service (gRPC)"};
  CommonFlags common;
  ServerFlags server_flags;
  // Loopback unless told otherwise: without --token-file anyone who reaches the port may
  // localize (deployments pass --listen 0.0.0.0:50052 with a token or TLS).
  server_flags.listen = "127.0.0.1:50052";
  LocalizerFlags flags;
  AddCommonFlags(&app, &common);
  AddServerFlags(&app, &server_flags);
  app.get_option("--max-message-mb")
      ->description(
          "Largest request message accepted (MiB); default: what --max-image-mb needs (four "
          "images plus 1 MiB); smaller values are refused")
      ->default_str("");
  AddLocalizerFlags(&app, &flags);
  NOCTUA_CLI_PARSE(app, argc, argv);
  const char* kName = "noctua-localizer";

  StatusOr<NoctuaConfig> config = SetUpProcess(common, "localizer");
  if (!config.ok()) return ReportFatal(kName, config.status());

  LocalizationServiceOptions options;
  options.workers = flags.workers;
  options.queue_capacity = flags.queue_size;
  options.max_batch = flags.max_batch;
  options.max_keyframes = flags.max_keyframes;
  options.max_keyframe_bytes = static_cast<int64_t>(flags.max_keyframe_mb * 1048576.0);
  options.limits.max_width = flags.max_image_width;
  options.limits.max_height = flags.max_image_height;
  options.limits.max_image_bytes = static_cast<int64_t>(flags.max_image_mb * 1048576.0);
  options.limits.max_ransac_iterations = flags.max_ransac_iterations;
  if (Status s = options.limits.Validate(); !s.ok()) return ReportFatal(kName, s);
  if (!flags.model_dir.empty() && flags.model_dir[0] != '/') {
    return ReportFatal(kName, InvalidArgumentError("--model-dir: must be an absolute path"));
  }
  if (!(flags.max_checkpoint_mb > 0)) {
    return ReportFatal(kName, InvalidArgumentError("--max-checkpoint-mb: must be > 0"));
  }
  options.model_dir = flags.model_dir;
  options.max_checkpoint_bytes = static_cast<int64_t>(flags.max_checkpoint_mb * 1048576.0);
  options.max_request_seconds = flags.max_request_seconds;
  options.ransac = config->ransac;
  StatusOr<CameraMounting> mounting = config->camera.Mounting();
  if (!mounting.ok()) return ReportFatal(kName, mounting.status());
  options.mounting = *mounting;

  // The gRPC receive limit follows the image limit: big enough for four maximal images, not
  // the library's 4 MB default, nor an unbounded 2 GB.
  const int needed_mb = static_cast<int>(
      std::ceil(static_cast<double>(options.limits.MaxMessageBytes()) / 1048576.0));
  if (app.get_option("--max-message-mb")->count() == 0) {
    server_flags.max_message_mb = needed_mb;
  } else if (server_flags.max_message_mb < needed_mb) {
    return ReportFatal(kName, InvalidArgumentError(fmt::format(
                                  "--max-message-mb {}: requests within --max-image-mb {} need "
                                  "{} MiB",
                                  server_flags.max_message_mb, flags.max_image_mb, needed_mb)));
  }

  LocalizerAuth auth;
  const bool loopback = server_flags.listen.rfind("127.", 0) == 0 ||
                        server_flags.listen.rfind("localhost:", 0) == 0 ||
                        server_flags.listen.rfind("[::1]:", 0) == 0;
  if (flags.token_file.empty() && !loopback) {
    spdlog::warn("listening on {} without --token-file: any client that reaches it may "
                 "localize and read the model's info", server_flags.listen);
  }
  std::string localize_token, admin_token;
  if (!flags.token_file.empty()) {
    StatusOr<std::string> t = LoadToken(flags.token_file);
    if (!t.ok()) return ReportFatal(kName, t.status());
    localize_token = *t;
    auth.localize = TokenChecker(localize_token, "localize");
  }
  if (!flags.admin_token_file.empty()) {
    StatusOr<std::string> t = LoadToken(flags.admin_token_file, "--admin-token-file");
    if (!t.ok()) return ReportFatal(kName, t.status());
    admin_token = *t;
    if (admin_token == localize_token) {
      return ReportFatal(kName, InvalidArgumentError(
          "--admin-token-file: the same token as --token-file's (a robot could then swap the "
          "model)"));
    }
    auth.admin = TokenChecker(admin_token, "admin");
    auth.admin.RecogniseOtherRole(localize_token, "localize");
    auth.localize.RecogniseOtherRole(admin_token, "admin");
  }
  StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials = MakeCredentials(flags);
  if (!credentials.ok()) return ReportFatal(kName, credentials.status());

  const NoctuaConfig cfg = *config;
  ModelHolder models([cfg](const LocalizerSpec& spec) -> StatusOr<std::unique_ptr<Localizer>> {
#if NOCTUA_HAVE_LOCALIZE
    return CreateLocalizer(spec, cfg);
#else
    return UnimplementedError("this build has no core/localize library");
#endif
  }, MatchBatcherOptions{cfg.inference.batch_max, cfg.inference.batch_wait_us});
  MetricsRegistry metrics;

  // Health follows the model: SERVING from the first successful load on. The flag keeps a
  // late load from touching the server while it shuts down.
  ServerShell shell(server_flags);
  std::mutex health_mu;
  bool shell_up = false;
  const std::vector<std::string> service_names = {"noctua.v1.Localization"};
  options.on_load = [&](const LoadedModel&) {
    std::lock_guard<std::mutex> lock(health_mu);
    if (shell_up) shell.SetServing(true, service_names);
  };

  LocalizationService service(options, &models, auth, &metrics);
  if (Status s = shell.Start({&service}, *credentials); !s.ok()) return ReportFatal(kName, s);
  {
    std::lock_guard<std::mutex> lock(health_mu);
    shell_up = true;
    shell.SetServing(false, service_names);  // no model loaded yet
  }
  spdlog::info("max request message {} MiB (--max-image-mb {}), {} workers, queue {}{}{}{}",
               server_flags.max_message_mb, flags.max_image_mb, flags.workers, flags.queue_size,
               auth.localize.enabled() ? ", token required" : "",
               auth.admin.enabled() ? ", ReloadModel with the admin token" : "",
               *credentials ? ", TLS" : "");

  MetricsHttpServer metrics_http([&metrics] { return metrics.RenderPrometheus(); });
  if (flags.metrics_port >= 0) {
    Status s = metrics_http.Start(flags.metrics_address, flags.metrics_port);
    if (s.ok() && !flags.metrics_port_file.empty()) {
      s = WriteFileAtomic(flags.metrics_port_file, std::to_string(metrics_http.port()) + "\n")
              .WithContext("--metrics-port-file");
    }
    if (!s.ok()) {
      shell.Shutdown();
      return ReportFatal(kName, s);
    }
  }

  LocalizerSpec spec;
  spec.method = flags.method;
  spec.checkpoint = flags.checkpoint;
  spec.device = flags.device;
  if (!spec.method.empty()) {
    if (Status s = service.Reload(spec); !s.ok()) {
      shell.Shutdown();
      return ReportFatal(kName, s.WithContext("--method/--checkpoint"));
    }
  } else {
    spdlog::warn("no --method: NOT_SERVING until a ReloadModel call loads a model");
  }

  {
    ReloadOnSighup reloader(&service, &models, spec);
    sigset_t stop;
    sigemptyset(&stop);
    sigaddset(&stop, SIGTERM);
    sigaddset(&stop, SIGINT);
    int sig = 0;
    sigwait(&stop, &sig);
    spdlog::info("received {}, shutting down (grace {} s)", sig == SIGTERM ? "SIGTERM" : "SIGINT",
                 server_flags.shutdown_grace_s);
  }
  {
    std::lock_guard<std::mutex> lock(health_mu);
    shell_up = false;
  }
  shell.SetServing(false, service_names);
  shell.Shutdown();  // waits for the calls in flight (the workers keep running until then)
  service.Shutdown();
  metrics_http.Stop();
  spdlog::info("stopped");
  return 0;
}

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) { return noctua::Main(argc, argv); }
