// `noctua job submit|status|list|watch|cancel`: the client of the coordinator's Jobs service
// (docs/distributed.md). The job's config is the effective NoctuaConfig of the global
// --config/--set flags; `submit` prints the new job id on stdout (for scripts) and, with
// --watch, follows it like `watch`. `watch` draws a live progress line on a terminal (one
// line per change otherwise) and exits 0 when the job succeeds, 1 when it fails or is
// cancelled.
#ifndef NOCTUA_CLIENT_JOB_COMMAND_H_
#define NOCTUA_CLIENT_JOB_COMMAND_H_

#include <functional>

#include <CLI/CLI.hpp>

#include "core/config/command_line.h"

namespace noctua {

// Registers the subcommand; `run` is set to the function main() calls when it was chosen.
void AddJobCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_JOB_COMMAND_H_
