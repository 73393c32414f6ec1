// A bounded loopback load on noctua-localizer: starts the server (port 0 on 127.0.0.1), then N
// client threads, each on its own channel, send LocalizePair back to back for T seconds per
// phase and stop by themselves. Phases: "inline" (both pairs in every request, PNG bytes, or
// uncompressed pixels with --raw) and "keyframe" (the source registered once, requests carry
// its id). Reports per phase the
// requests, errors, throughput and latency percentiles, and the server's resident memory
// (VmRSS) after warm-up and after the load. Exits non-zero if any request failed.
//
//   localize_load_bench --pair-dir DIR [--clients 4] [--seconds 10] [--workers 2]
//                       [--localizer PATH] [--method sift] [--set path=value ...] [--raw]
// DIR holds source_left.png, source_right.png, target_left.png, target_right.png and
// calibration.json (tests/localize_service/write_test_pair writes such a directory).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <grpcpp/grpcpp.h>
#include <nlohmann/json.hpp>

#include "core/data/image_codec.h"
#include "core/util/files.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "noctua/v1/localization.grpc.pb.h"

namespace {

using Clock = std::chrono::steady_clock;
using noctua::v1::LocalizePairRequest;

long RssKiB(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())));
  return v[i];
}

struct PhaseResult {
  std::string name;
  int64_t requests = 0, errors = 0;
  double seconds = 0;
  std::vector<double> latencies_ms;
  std::string first_error;
};

PhaseResult RunPhase(const std::string& name, const std::string& address, int clients,
                     double seconds, const LocalizePairRequest& request) {
  PhaseResult result;
  result.name = name;
  std::mutex mu;
  const Clock::time_point start = Clock::now();
  const Clock::time_point end = start + std::chrono::milliseconds(static_cast<int64_t>(seconds * 1e3));
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      grpc::ChannelArguments args;
      args.SetInt("noctua.bench.client", c);  // a channel of its own per client
      auto stub = noctua::v1::Localization::NewStub(
          grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
      std::vector<double> lat;
      int64_t errors = 0;
      std::string first_error;
      while (Clock::now() < end) {
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
        noctua::v1::LocalizePairResponse response;
        const Clock::time_point t0 = Clock::now();
        grpc::Status s = stub->LocalizePair(&ctx, request, &response);
        lat.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        if (!s.ok() || response.outcome() != noctua::v1::OUTCOME_LOCALIZED) {
          ++errors;
          if (first_error.empty()) {
            first_error = s.ok() ? "outcome " + response.outcome_name() : s.error_message();
          }
        }
      }
      std::lock_guard<std::mutex> lock(mu);
      result.requests += static_cast<int64_t>(lat.size());
      result.errors += errors;
      if (result.first_error.empty()) result.first_error = first_error;
      result.latencies_ms.insert(result.latencies_ms.end(), lat.begin(), lat.end());
    });
  }
  for (std::thread& t : threads) t.join();
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  return result;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"localize_load_bench: bounded loopback load on noctua-localizer"};
  std::string pair_dir, localizer, method = "sift";
  int clients = 4, workers = 2;
  double seconds = 10;
  std::vector<std::string> settings, extra_server_args;
  bool raw = false;
  app.add_option("--pair-dir", pair_dir, "Directory with the four PNGs and calibration.json")
      ->required();
  app.add_option("--localizer", localizer, "noctua-localizer binary (default: next to bin/)");
  app.add_option("--method", method, "Method the server serves")->capture_default_str();
  app.add_option("--clients", clients, "Concurrent clients")->capture_default_str()->check(CLI::Range(1, 256));
  app.add_option("--seconds", seconds, "Length of each phase")->capture_default_str()->check(CLI::Range(0.1, 600.0));
  app.add_option("--workers", workers, "Server workers")->capture_default_str()->check(CLI::Range(1, 64));
  app.add_option("--set", settings, "Config overrides passed to the server (path=value)");
  app.add_option("--server-arg", extra_server_args,
                 "Extra argument for noctua-localizer, e.g. --server-arg=--device "
                 "--server-arg=cuda:0 (repeatable)");
  app.add_flag("--raw", raw, "Send uncompressed pixels (decoded here once) instead of PNG bytes");
  CLI11_PARSE(app, argc, argv);
  if (localizer.empty()) {
    localizer = std::string(NOCTUA_BIN_DIR) + "/noctua-localizer";
  }

  // The request, from the files.
  LocalizePairRequest request;
  const char* names[] = {"source_left", "source_right", "target_left", "target_right"};
  noctua::v1::Image* images[] = {request.mutable_source()->mutable_left(),
                                 request.mutable_source()->mutable_right(),
                                 request.mutable_target()->mutable_left(),
                                 request.mutable_target()->mutable_right()};
  for (int i = 0; i < 4; ++i) {
    auto bytes = noctua::ReadFileToString(pair_dir + "/" + names[i] + ".png");
    if (!bytes.ok()) {
      std::fprintf(stderr, "%s\n", bytes.status().ToString().c_str());
      return 2;
    }
    if (!raw) {
      images[i]->set_encoded(*bytes);
      continue;
    }
    auto decoded = noctua::DecodePng(*bytes);
    if (!decoded.ok()) {
      std::fprintf(stderr, "%s\n", decoded.status().ToString().c_str());
      return 2;
    }
    noctua::v1::RawImage* r = images[i]->mutable_raw();
    r->set_width(decoded->width());
    r->set_height(decoded->height());
    r->set_channels(decoded->channels());
    r->set_pixels(reinterpret_cast<const char*>(decoded->data()), decoded->size_bytes());
  }
  auto calib_text = noctua::ReadFileToString(pair_dir + "/calibration.json");
  if (!calib_text.ok()) {
    std::fprintf(stderr, "%s\n", calib_text.status().ToString().c_str());
    return 2;
  }
  const nlohmann::json calib = nlohmann::json::parse(*calib_text);
  for (auto* pair : {request.mutable_source(), request.mutable_target()}) {
    auto* c = pair->mutable_calibration();
    c->set_fu(calib.at("fu"));
    c->set_fv(calib.at("fv"));
    c->set_cu(calib.at("cu"));
    c->set_cv(calib.at("cv"));
    c->set_baseline(calib.at("baseline"));
  }

  // The server.
  const std::string port_file = "/tmp/noctua_load_bench_port_" + std::to_string(::getpid());
  ::unlink(port_file.c_str());
  std::vector<std::string> server_args = {localizer, "--listen", "127.0.0.1:0", "--port-file",
                                          port_file, "--method", method, "--workers",
                                          std::to_string(workers), "--queue-size",
                                          std::to_string(std::max(32, 2 * clients)),
                                          "--log-level", "warn"};
  for (const std::string& s : settings) {
    server_args.push_back("--set");
    server_args.push_back(s);
  }
  server_args.insert(server_args.end(), extra_server_args.begin(), extra_server_args.end());
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::vector<char*> c;
    for (std::string& a : server_args) c.push_back(a.data());
    c.push_back(nullptr);
    ::execv(c[0], c.data());
    ::_exit(127);
  }
  auto stop_server = [&] {
    ::kill(pid, SIGTERM);
    int status = 0;
    ::waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  int port = 0;
  for (int i = 0; i < 600 && port == 0; ++i) {
    std::ifstream in(port_file);
    if (!(in >> port)) port = 0;
    if (port == 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (port == 0) {
    std::fprintf(stderr, "the server did not start\n");
    stop_server();
    return 1;
  }
  const std::string address = "127.0.0.1:" + std::to_string(port);
  auto health = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  bool serving = false;
  for (int i = 0; i < 600 && !serving; ++i) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    grpc::health::v1::HealthCheckResponse r;
    serving = health->Check(&ctx, {}, &r).ok() &&
              r.status() == grpc::health::v1::HealthCheckResponse::SERVING;
    if (!serving) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (!serving) {
    std::fprintf(stderr, "the server never became SERVING\n");
    stop_server();
    return 1;
  }

  // Warm-up, then the keyframe for the second phase.
  auto stub = noctua::v1::Localization::NewStub(
      grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  for (int i = 0; i < 3; ++i) {
    grpc::ClientContext ctx;
    noctua::v1::LocalizePairResponse r;
    grpc::Status s = stub->LocalizePair(&ctx, request, &r);
    if (!s.ok()) {
      std::fprintf(stderr, "warm-up: %s\n", s.error_message().c_str());
      stop_server();
      return 1;
    }
  }
  grpc::ClientContext reg_ctx;
  noctua::v1::RegisterKeyframeRequest reg;
  *reg.mutable_keyframe() = request.source();
  noctua::v1::RegisterKeyframeResponse reg_response;
  if (grpc::Status s = stub->RegisterKeyframe(&reg_ctx, reg, &reg_response); !s.ok()) {
    std::fprintf(stderr, "RegisterKeyframe: %s\n", s.error_message().c_str());
    stop_server();
    return 1;
  }
  LocalizePairRequest by_keyframe = request;
  by_keyframe.set_source_keyframe_id(reg_response.keyframe_id());

  const long rss_before = RssKiB(pid);
  std::vector<PhaseResult> phases;
  phases.push_back(RunPhase("inline", address, clients, seconds, request));
  phases.push_back(RunPhase("keyframe", address, clients, seconds, by_keyframe));
  const long rss_after = RssKiB(pid);
  const int exit_code = stop_server();

  std::printf("noctua-localizer loopback load: %s, %d clients, %d workers, %.0f s per phase\n",
              method.c_str(), clients, workers, seconds);
  std::printf("%-9s %9s %7s %9s %9s %9s %9s %9s\n", "phase", "requests", "errors", "req/s",
              "p50 ms", "p90 ms", "p99 ms", "max ms");
  int64_t errors = 0;
  for (const PhaseResult& p : phases) {
    errors += p.errors;
    std::printf("%-9s %9lld %7lld %9.1f %9.2f %9.2f %9.2f %9.2f\n", p.name.c_str(),
                static_cast<long long>(p.requests), static_cast<long long>(p.errors),
                static_cast<double>(p.requests) / p.seconds, Percentile(p.latencies_ms, 0.5),
                Percentile(p.latencies_ms, 0.9), Percentile(p.latencies_ms, 0.99),
                Percentile(p.latencies_ms, 1.0));
    if (!p.first_error.empty()) std::printf("  first error: %s\n", p.first_error.c_str());
  }
  std::printf("server RSS: %.1f MiB after warm-up, %.1f MiB after the load (%+.1f MiB)\n",
              rss_before / 1024.0, rss_after / 1024.0, (rss_after - rss_before) / 1024.0);
  std::printf("server exit code after SIGTERM: %d\n", exit_code);
  return errors == 0 && exit_code == 0 ? 0 : 1;
}
