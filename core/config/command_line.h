// The command-line conventions every Noctua binary shares (CLI11): --log-level, --config and
// --set, parsed the same way everywhere, and one exit path for --help and flag errors.
//
//   CLI::App app{"noctua-localizer: ..."};
//   CommonFlags common;
//   AddCommonFlags(&app, &common);
//   ... app.add_option(...) ...
//   NOCTUA_CLI_PARSE(app, argc, argv);      // prints help / errors and returns their code
//   StatusOr<NoctuaConfig> config = SetUpProcess(common, "noctua-localizer");
#ifndef NOCTUA_CORE_CONFIG_COMMAND_LINE_H_
#define NOCTUA_CORE_CONFIG_COMMAND_LINE_H_

#include <string>
#include <string_view>
#include <vector>

#include <CLI/CLI.hpp>

#include "core/config/config.h"
#include "core/util/status.h"

namespace noctua {

struct CommonFlags {
  std::string log_level = "info";
  std::string config_path;             // JSON config file; empty: the defaults
  std::vector<std::string> overrides;  // --set path=value, applied after the file
};

// Adds --log-level, --config and --set to `app` (and to all its subcommands, which inherit
// them when added with fallthrough).
void AddCommonFlags(CLI::App* app, CommonFlags* flags);

// Starts logging at the requested level and loads the config. An error names the flag or
// field; the caller prints it and exits with code 2.
StatusOr<NoctuaConfig> SetUpProcess(const CommonFlags& flags, std::string_view process_name);

// Prints `status` as "<process>: error: <message>" on stderr and returns exit code 2 for
// INVALID_ARGUMENT (a usage problem), 1 otherwise.
int ReportFatal(std::string_view process_name, const Status& status);

}  // namespace noctua

// Parses argv into `app`; on --help or a flag error prints the message and returns the exit
// code from the enclosing function (0 for --help, non-zero for errors).
#define NOCTUA_CLI_PARSE(app, argc, argv) \
  do {                                    \
    try {                                 \
      (app).parse((argc), (argv));        \
    } catch (const CLI::ParseError& e) {  \
      return (app).exit(e);               \
    }                                     \
  } while (false)

#endif  // NOCTUA_CORE_CONFIG_COMMAND_LINE_H_
