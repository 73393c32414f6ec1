// Step time of the distributed service with 1 and 2 CPU worker processes: an in-process
// coordinator on loopback and real noctua-worker processes training the toy model with a
// fixed global batch (so 2 workers each do half the work per step, plus the all-reduce).
// The time per step is measured from the coordinator's progress between a warm-up step and
// the end of the run; the first steps (process start, group set-up) are excluded.
//
//   build-*/bench/dist_step_bench [--workers 1,2] [--steps 80] [--batch 64] [--hidden 512]
//                                 [--layers 3] [--threads 1] [--bucket-mb 25]
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <thread>

#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include "server/coordinator/coordinator.h"

namespace noctua {
namespace {

const std::string kBin = NOCTUA_BIN_DIR;

pid_t Spawn(const std::vector<std::string>& argv, const std::string& log) {
  std::fflush(stdout);  // or the child inherits and repeats what is buffered
  std::vector<std::string> args = argv;
  std::vector<char*> c;
  for (auto& a : args) c.push_back(a.data());
  c.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    FILE* f = std::freopen(log.c_str(), "a", stdout);
    if (f) ::dup2(::fileno(stdout), 2);
    ::execv(c[0], c.data());
    ::_exit(127);
  }
  return pid;
}

struct Result {
  double step_ms = 0;
  int64_t steps = 0;
  bool ok = false;
};

Result RunOnce(int workers, bool overlap, int steps, int batch, int hidden, int layers, int threads,
               double bucket_mb) {
  const std::string dir = "/tmp/noctua_step_bench_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir + "/ck");
  CoordinatorOptions o;
  o.store.state_dir = dir + "/state";
  auto coordinator = std::move(*Coordinator::Create(o));
  coordinator->Start();
  int port = 0;
  grpc::ServerBuilder b;
  b.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  for (grpc::Service* s : coordinator->services()) b.RegisterService(s);
  auto server = b.BuildAndStart();

  v1::JobSpec spec;
  spec.set_model("toy-regression");
  spec.set_model_options("{\"hidden\": " + std::to_string(hidden) + ", \"layers\": " +
                         std::to_string(layers) + "}");
  spec.set_num_samples(static_cast<int64_t>(batch) * steps);
  spec.set_config_json("{\"train\": {\"epochs\": 1, \"batch_size\": " + std::to_string(batch) +
                       ", \"learning_rate\": 0.001}}");
  spec.set_min_workers(workers);
  spec.set_checkpoint_dir(dir + "/ck");
  const std::string job = coordinator->store()->Submit(spec)->job_id();
  std::vector<pid_t> pids;
  for (int w = 0; w < workers; ++w) {
    std::vector<std::string> args = {kBin + "/noctua-worker", "--coordinator",
                                     "127.0.0.1:" + std::to_string(port), "--job", job,
                                     "--threads", std::to_string(threads), "--bucket-mb",
                                     std::to_string(bucket_mb), "--log-level", "warn"};
    if (!overlap) args.push_back("--no-overlap");
    pids.push_back(Spawn(args, dir + "/worker" + std::to_string(w) + ".log"));
  }
  const int64_t warmup = std::min(10, steps / 4), until = steps - 2;
  std::chrono::steady_clock::time_point ta, tb;
  int64_t ga = -1, gb = -1;
  Result r;
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::minutes(5);
  while (std::chrono::steady_clock::now() < give_up) {
    auto st = coordinator->store()->Get(job);
    const auto now = std::chrono::steady_clock::now();
    if (ga < 0 && st->global_step() >= warmup) {
      ga = st->global_step();
      ta = now;
    }
    if (gb < 0 && st->global_step() >= until) {
      gb = st->global_step();
      tb = now;
    }
    if (st->state() == v1::JOB_SUCCEEDED) {
      r.ok = gb > ga && ga >= 0;
      break;
    }
    if (st->state() == v1::JOB_FAILED) break;
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  for (pid_t p : pids) ::waitpid(p, nullptr, 0);
  coordinator->Stop();
  server->Shutdown(std::chrono::system_clock::now());
  if (r.ok) {
    r.steps = gb - ga;
    r.step_ms = std::chrono::duration<double, std::milli>(tb - ta).count() / static_cast<double>(r.steps);
  }
  std::filesystem::remove_all(dir);
  return r;
}

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) {
  using namespace noctua;
  CLI::App app{"dist_step_bench: step time with 1 and 2 CPU workers"};
  std::vector<int> workers = {1, 2};
  int steps = 80, batch = 64, hidden = 512, layers = 3, threads = 1;
  double bucket_mb = 25;
  app.add_option("--workers", workers, "World sizes to run")->delimiter(',');
  app.add_option("--steps", steps, "Optimiser steps per run");
  app.add_option("--batch", batch, "Global batch (pairs per step)");
  app.add_option("--hidden", hidden, "Toy model width");
  app.add_option("--layers", layers, "Toy model hidden layers");
  app.add_option("--threads", threads, "Intra-op threads per worker");
  app.add_option("--bucket-mb", bucket_mb, "Gradient bucket size");
  CLI11_PARSE(app, argc, argv);
  spdlog::set_level(spdlog::level::warn);
  const long params = 8L * hidden + hidden + (layers - 1) * (static_cast<long>(hidden) * hidden + hidden) +
                      hidden * 2L + 2;
  std::printf("toy-regression: %d hidden layers of %d (%ld parameters, %.2f MB of gradients), "
              "global batch %d, %d threads per worker\n",
              layers, hidden, params, params * 4 / 1e6, batch, threads);
  std::printf("%8s %8s %12s %12s %8s\n", "workers", "overlap", "ms/step", "pairs/s", "steps");
  for (int w : workers) {
    for (bool overlap : {true, false}) {
      if (w == 1 && !overlap) continue;  // nothing to overlap with one worker
      Result r = RunOnce(w, overlap, steps, batch, hidden, layers, threads, bucket_mb);
      if (!r.ok) {
        std::printf("%8d %8s %12s\n", w, overlap ? "on" : "off", "failed");
        continue;
      }
      std::printf("%8d %8s %12.2f %12.0f %8lld\n", w, overlap ? "on" : "off", r.step_ms,
                  batch / (r.step_ms / 1000), static_cast<long long>(r.steps));
      std::fflush(stdout);
    }
  }
  return 0;
}
