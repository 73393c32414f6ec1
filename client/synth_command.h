// `noctua synth`: renders a day/night world in the UTIAS layout (docs/synth.md), optionally
// with a contact sheet of the same places by day, at dusk and at night (--preview).
// `noctua synth-check`: measures how hard the nights are with a classical pipeline (SIFT,
// SGBM, RANSAC) and prints the table docs/synth.md reports.
#ifndef NOCTUA_CLIENT_SYNTH_COMMAND_H_
#define NOCTUA_CLIENT_SYNTH_COMMAND_H_

#include <CLI/CLI.hpp>
#include <functional>

#include "core/config/command_line.h"

namespace noctua {

// Registers both subcommands; `run` is set to the function main() calls when one was chosen.
void AddSynthCommands(CLI::App* app, const CommonFlags* common, std::function<int()>* run);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_SYNTH_COMMAND_H_
