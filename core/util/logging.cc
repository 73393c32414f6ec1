#include "core/util/logging.h"

#include <string>

#include <fmt/format.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

namespace noctua {

Status InitLogging(std::string_view level, std::string_view process_name) {
  spdlog::level::level_enum parsed = spdlog::level::from_str(std::string(level));
  // from_str maps unknown names to "off"; only "off" itself may mean off.
  if (parsed == spdlog::level::off && level != "off") {
    return InvalidArgumentError(
        fmt::format("--log-level: unknown level '{}' (expected one of {})", level, kLogLevels));
  }
  std::string name(process_name);
  std::shared_ptr<spdlog::logger> logger = spdlog::get(name);
  if (!logger) logger = spdlog::stderr_color_mt(name);  // registers it; a second call reuses it
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%^%l%$] [%n] %v");
  spdlog::set_level(parsed);
  return Status::Ok();
}

}  // namespace noctua
