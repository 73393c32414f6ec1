// `noctua eval`: runs methods on a manifest's test pairs and prints the paper's Table 1
// columns, overall and by darkness (core/localize/evaluation.h).
#ifndef NOCTUA_CLIENT_EVAL_COMMAND_H_
#define NOCTUA_CLIENT_EVAL_COMMAND_H_

#include <functional>

#include <CLI/CLI.hpp>

#include "core/config/command_line.h"

namespace noctua {

void AddEvalCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_EVAL_COMMAND_H_
