#include "core/config/command_line.h"

#include <cstdio>

#include "core/util/logging.h"

namespace noctua {

void AddCommonFlags(CLI::App* app, CommonFlags* flags) {
  // Wide enough that specs like "--shutdown-grace FLOAT:NONNEGATIVE=10" keep a gap before
  // their description (tests/binaries checks every flag line).
  app->get_formatter()->column_width(50);
  app->add_option("--log-level", flags->log_level,
                  "Log verbosity: " + std::string(kLogLevels))
      ->capture_default_str();
  app->add_option("--config", flags->config_path,
                  "JSON config file (any subset of the fields that `noctua config` prints)");
  app->add_option("--set", flags->overrides,
                  "Override one config field after the file, e.g. --set ransac.iterations=100 "
                  "(repeatable)")
      ->allow_extra_args(false);
}

StatusOr<NoctuaConfig> SetUpProcess(const CommonFlags& flags, std::string_view process_name) {
  NOCTUA_RETURN_IF_ERROR(InitLogging(flags.log_level, process_name));
  return LoadConfig(flags.config_path, flags.overrides);
}

int ReportFatal(std::string_view process_name, const Status& status) {
  std::fprintf(stderr, "%.*s: error: %s\n", static_cast<int>(process_name.size()),
               process_name.data(), status.ToString().c_str());
  return status.code() == StatusCode::kInvalidArgument ? 2 : 1;
}

}  // namespace noctua
