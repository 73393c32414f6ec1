// noctua-localizer: the LocalizePair service (docs/design.md). Health reports NOT_SERVING
// until a model is loaded.
#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "core/config/command_line.h"
#include "server/grpc_server.h"

int main(int argc, char** argv) {
  using namespace noctua;
  ServerShell::BlockShutdownSignals();
  CLI::App app{"noctua-localizer: the LocalizePair localization service (gRPC)"};
  CommonFlags common;
  ServerFlags server_flags;
  server_flags.listen = "0.0.0.0:50052";
  std::string checkpoint;
  AddCommonFlags(&app, &common);
  AddServerFlags(&app, &server_flags);
  app.add_option("--checkpoint", checkpoint,
                 "Model checkpoint to serve (not needed by the classical methods)");
  NOCTUA_CLI_PARSE(app, argc, argv);

  StatusOr<NoctuaConfig> config = SetUpProcess(common, "localizer");
  if (!config.ok()) return ReportFatal("noctua-localizer", config.status());
  ServerShell shell(server_flags);
  if (Status s = shell.Start({}); !s.ok()) return ReportFatal("noctua-localizer", s);
  shell.SetServing(false);  // no model loaded yet
  shell.WaitForShutdownSignal();
  return 0;
}
