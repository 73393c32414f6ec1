// `noctua data ...`: the dataset tools.
//   noctua data check --data DIR             validate a dataset in the UTIAS layout, summarise it
//   noctua data manifest --data DIR --out F  draw the train/test pairs (paper protocol), write F
//   noctua data disparity-error --data DIR   SGBM disparity against rendered true depth
#ifndef NOCTUA_CLIENT_DATA_COMMAND_H_
#define NOCTUA_CLIENT_DATA_COMMAND_H_

#include <CLI/CLI.hpp>
#include <functional>

#include "core/config/command_line.h"

namespace noctua {

// Registers the subcommand group; `run` is set to the function main() calls when one was chosen.
void AddDataCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_DATA_COMMAND_H_
