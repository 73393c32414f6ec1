// noctua-worker: one data-parallel training rank (docs/distributed.md). It reaches the
// coordinator at --coordinator, joins whichever job needs workers (or --job), trains its
// shard of every step with the other ranks, and exits when the job is done. SIGTERM or
// SIGINT: finish the step in progress, leave the group, exit 0 (a second signal exits at
// once). The worker starts no child processes.
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <thread>

#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include "core/config/command_line.h"
#include "rpc/tls.h"
#include "rpc/token.h"
#ifdef NOCTUA_WORKER_WITH_TORCH
#include <ATen/Parallel.h>

#include "worker/model_registry.h"
#include "worker/worker.h"
#endif

namespace {

// Stop signals are turned into bytes on a pipe that a watcher thread reads: libraries start
// threads before main() (so blocking the signals there is not enough), and a handler is the
// one thing every thread honours. write() is async-signal-safe.
int g_signal_pipe[2] = {-1, -1};

extern "C" void OnStopSignal(int sig) {
  const char c = static_cast<char>(sig);
  const ssize_t n = ::write(g_signal_pipe[1], &c, 1);
  (void)n;
}

void InstallStopHandlers() {
  if (::pipe2(g_signal_pipe, O_CLOEXEC) != 0) return;
  struct sigaction sa {};
  sa.sa_handler = OnStopSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  ::sigaction(SIGTERM, &sa, nullptr);
  ::sigaction(SIGINT, &sa, nullptr);
}

// Blocks until a stop signal arrives; returns it.
int NextStopSignal() {
  char c = 0;
  while (::read(g_signal_pipe[0], &c, 1) < 0 && errno == EINTR) {
  }
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace noctua;
  InstallStopHandlers();

  CLI::App app{"noctua-worker: a data-parallel training worker"};
  CommonFlags common;
  std::string coordinator = "127.0.0.1:50051";
  std::string device = "cpu";
  std::string workdir = "noctua-worker";
  double connect_timeout_s = 30;
  std::string token_file;
  TlsFlags tls;
#ifdef NOCTUA_WORKER_WITH_TORCH
  WorkerOptions options;
#endif
  std::string name, host = "127.0.0.1", job, sample_log, final_state_dir;
  double coordinator_timeout_s = 60, bucket_mb = 25;
  bool no_overlap = false, keep_serving = false;
  int threads = 0;
  AddCommonFlags(&app, &common);
  app.add_option("--coordinator", coordinator, "Coordinator address (host:port)")
      ->capture_default_str();
  app.add_option("--device", device, "Compute device: cpu (Gloo), cuda or cuda:N (NCCL)")
      ->capture_default_str();
  app.add_option("--workdir", workdir, "Scratch directory for this worker")->capture_default_str();
  app.add_option("--connect-timeout", connect_timeout_s,
                 "Seconds to wait for the coordinator to answer")
      ->capture_default_str();
  app.add_option("--token-file", token_file,
                 "File holding the coordinator's worker token (noctua-coordinator "
                 "--worker-token-file; default: $NOCTUA_TOKEN)");
  AddClientTlsFlags(&app, &tls, "coordinator");
  app.add_option("--name", name, "Name shown in job listings (default: hostname:pid)");
  app.add_option("--host", host,
                 "Address this worker's collective binds and peers connect to (reachable by "
                 "every other worker)")
      ->capture_default_str();
  app.add_option("--job", job, "Serve only this job id (default: the oldest job needing workers)");
  app.add_option("--coordinator-timeout", coordinator_timeout_s,
                 "Give up after the coordinator has been unreachable this many seconds")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--bucket-mb", bucket_mb, "Gradient all-reduce bucket size (MiB)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_flag("--no-overlap", no_overlap,
               "All-reduce after backward instead of starting buckets during it");
  app.add_flag("--keep-serving", keep_serving,
               "After a job ends, or while none needs workers, keep looking for one");
  app.add_option("--sample-log", sample_log,
                 "Append one JSON line per micro-batch (round, rank, step, sample ids)");
  app.add_option("--final-state-dir", final_state_dir,
                 "Save this rank's final model state as <dir>/rank-<r>.nck");
  app.add_option("--threads", threads, "Intra-op CPU threads (0: libtorch's default)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  NOCTUA_CLI_PARSE(app, argc, argv);

  StatusOr<NoctuaConfig> config = SetUpProcess(common, "worker");
  if (!config.ok()) return ReportFatal("noctua-worker", config.status());
  StatusOr<std::string> token = LoadToken(token_file);
  if (!token.ok()) return ReportFatal("noctua-worker", token.status());
  StatusOr<std::shared_ptr<grpc::Channel>> channel = MakeChannel(coordinator, tls);
  if (!channel.ok()) return ReportFatal("noctua-worker", channel.status());
  const auto deadline = std::chrono::system_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(connect_timeout_s * 1e3));
  if (!(*channel)->WaitForConnected(deadline)) {
    return ReportFatal("noctua-worker",
                       UnavailableError("--coordinator " + coordinator + ": no answer within " +
                                        std::to_string(connect_timeout_s) + " s"));
  }
  spdlog::info("connected to coordinator {}", coordinator);
#ifdef NOCTUA_WORKER_WITH_TORCH
  if (threads > 0) at::set_num_threads(threads);
  options.name = name;
  options.host = host;
  options.device = device;
  options.job_id = job;
  options.token = *token;
  options.coordinator_timeout_s = coordinator_timeout_s;
  options.bucket_mb = bucket_mb;
  options.overlap = !no_overlap;
  options.keep_serving = keep_serving;
  options.sample_log = sample_log;
  options.final_state_dir = final_state_dir;
  const ModelRegistry registry = DefaultModelRegistry();
  Worker worker(options, *channel, &registry);
  std::thread watcher([&worker] {
    const int sig = NextStopSignal();
    spdlog::info("received {}: finishing the current step, then leaving",
                 sig == SIGTERM ? "SIGTERM" : "SIGINT");
    worker.RequestStop();
    std::_Exit(128 + NextStopSignal());  // a second signal: stop now
  });
  watcher.detach();  // blocked on the pipe until the process ends
  const Status s = worker.Run();
  if (!s.ok()) return ReportFatal("noctua-worker", s);
  return 0;
#else
  return ReportFatal("noctua-worker",
                     UnimplementedError("this build has no torch (NOCTUA_WITH_TORCH=OFF): it "
                                        "cannot train"));
#endif
}
