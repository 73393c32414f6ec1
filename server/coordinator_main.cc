// noctua-coordinator: holds training jobs, shards pairs across workers, runs rendezvous and
// fault handling (docs/design.md). This binary serves gRPC health and reflection; the job and
// worker services register on the same shell.
#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "core/config/command_line.h"
#include "core/util/files.h"
#include "server/grpc_server.h"

int main(int argc, char** argv) {
  using namespace noctua;
  ServerShell::BlockShutdownSignals();
  CLI::App app{"noctua-coordinator: the training-job coordinator (gRPC)"};
  CommonFlags common;
  ServerFlags server_flags;
  server_flags.listen = "0.0.0.0:50051";
  std::string state_dir = "noctua-state";
  AddCommonFlags(&app, &common);
  AddServerFlags(&app, &server_flags);
  app.add_option("--state-dir", state_dir, "Directory for the coordinator's persistent job state")
      ->capture_default_str();
  NOCTUA_CLI_PARSE(app, argc, argv);

  StatusOr<NoctuaConfig> config = SetUpProcess(common, "coordinator");
  if (!config.ok()) return ReportFatal("noctua-coordinator", config.status());
  if (Status s = MakeDirectories(state_dir); !s.ok()) {
    return ReportFatal("noctua-coordinator", s.WithContext("--state-dir"));
  }
  ServerShell shell(server_flags);
  if (Status s = shell.Start({}); !s.ok()) return ReportFatal("noctua-coordinator", s);
  shell.SetServing(true);
  spdlog::info("state in {}", state_dir);
  shell.WaitForShutdownSignal();
  return 0;
}
