// noctua-worker: one data-parallel training rank (docs/design.md). It reaches the
// coordinator at --coordinator and checks that it is healthy before joining.
#include <chrono>

#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include "core/config/command_line.h"

int main(int argc, char** argv) {
  using namespace noctua;
  CLI::App app{"noctua-worker: a data-parallel training worker"};
  CommonFlags common;
  std::string coordinator = "127.0.0.1:50051";
  std::string device = "cpu";
  std::string workdir = "noctua-worker";
  double connect_timeout_s = 30;
  AddCommonFlags(&app, &common);
  app.add_option("--coordinator", coordinator, "Coordinator address (host:port)")
      ->capture_default_str();
  app.add_option("--device", device, "Compute device: cpu, cuda or cuda:N")->capture_default_str();
  app.add_option("--workdir", workdir, "Scratch directory for this worker")->capture_default_str();
  app.add_option("--connect-timeout", connect_timeout_s,
                 "Seconds to wait for the coordinator to answer")
      ->capture_default_str();
  NOCTUA_CLI_PARSE(app, argc, argv);

  StatusOr<NoctuaConfig> config = SetUpProcess(common, "worker");
  if (!config.ok()) return ReportFatal("noctua-worker", config.status());
  auto channel = grpc::CreateChannel(coordinator, grpc::InsecureChannelCredentials());
  const auto deadline = std::chrono::system_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(connect_timeout_s * 1e3));
  if (!channel->WaitForConnected(deadline)) {
    return ReportFatal("noctua-worker",
                       UnavailableError("--coordinator " + coordinator + ": no answer within " +
                                        std::to_string(connect_timeout_s) + " s"));
  }
  spdlog::info("connected to coordinator {}", coordinator);
  return 0;
}
