// Logging setup. Noctua logs through spdlog's default logger (spdlog::info(...) and friends);
// this sets its level and format once per process, from the --log-level flag.
// Thread-safety: call InitLogging before starting threads; logging itself is thread-safe.
#ifndef NOCTUA_CORE_UTIL_LOGGING_H_
#define NOCTUA_CORE_UTIL_LOGGING_H_

#include <string_view>

#include "core/util/status.h"

namespace noctua {

// The accepted --log-level values, for help text.
inline constexpr std::string_view kLogLevels = "trace, debug, info, warn, error, critical, off";

// Sets the level ("trace" .. "off") and a "[time] [level] [name] message" pattern on stderr.
// `process_name` appears in every line so that logs of several processes can be told apart.
// INVALID_ARGUMENT for an unknown level (nothing changes).
Status InitLogging(std::string_view level, std::string_view process_name);

}  // namespace noctua

#endif  // NOCTUA_CORE_UTIL_LOGGING_H_
