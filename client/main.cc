// noctua: the client command line. Subcommands grow with the system; `noctua --help` lists
// them and `noctua <command> --help` documents each flag.
#include <cstdio>
#include <functional>

#include <CLI/CLI.hpp>

#include "client/data_command.h"
#include "client/demo_command.h"
#include "client/job_command.h"
#ifdef NOCTUA_HAVE_TORCH
#include "client/eval_command.h"
#include "client/figure_command.h"
#include "client/train_command.h"
#endif
#include "client/synth_command.h"
#ifdef NOCTUA_HAVE_LOCALIZE_COMMAND
#include "client/localize_command.h"
#endif
#include "core/config/command_line.h"
#include "core/util/json_fields.h"

namespace noctua {
namespace {

void AddConfigCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  auto describe = std::make_shared<bool>(false);
  CLI::App* cmd = app->add_subcommand(
      "config", "Print the effective config (defaults, then --config, then --set) as JSON");
  cmd->add_flag("--describe", *describe, "Print one line per field with its help instead");
  cmd->callback([common, describe, run] {
    *run = [common, describe] {
      StatusOr<NoctuaConfig> config = SetUpProcess(*common, "noctua");
      if (!config.ok()) return ReportFatal("noctua config", config.status());
      std::fputs((*describe ? DescribeFields(*config) : WriteJsonFields(*config)).c_str(),
                 stdout);
      return 0;
    };
  });
}

int Main(int argc, char** argv) {
  CLI::App app{"noctua: day-to-night visual localization (client and local harness)"};
  app.set_version_flag("--version", "noctua 0.1.0");
  app.require_subcommand(1);
  app.fallthrough();
  CommonFlags common;
  AddCommonFlags(&app, &common);
  std::function<int()> run;
  AddConfigCommand(&app, &common, &run);
  AddDemoCommand(&app, &common, &run);
  AddJobCommand(&app, &common, &run);
  AddDataCommand(&app, &common, &run);
  AddSynthCommands(&app, &common, &run);
#ifdef NOCTUA_HAVE_LOCALIZE_COMMAND
  AddLocalizeCommand(&app, &common, &run);
#endif
#ifdef NOCTUA_HAVE_TORCH
  AddTrainCommand(&app, &common, &run);
  AddEvalCommand(&app, &common, &run);
  AddFigureCommand(&app, &common, &run);
#endif
  NOCTUA_CLI_PARSE(app, argc, argv);
  return run ? run() : 0;
}

}  // namespace
}  // namespace noctua

int main(int argc, char** argv) { return noctua::Main(argc, argv); }
