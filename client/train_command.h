// `noctua train --local`: trains any method of the registry in this process
// (core/train/local_trainer.h), printing a progress line per report.
#ifndef NOCTUA_CLIENT_TRAIN_COMMAND_H_
#define NOCTUA_CLIENT_TRAIN_COMMAND_H_

#include <functional>

#include <CLI/CLI.hpp>

#include "core/config/command_line.h"

namespace noctua {

void AddTrainCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_TRAIN_COMMAND_H_
