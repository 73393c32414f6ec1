// `noctua demo`: the main job in miniature. At this stage it exercises the geometry core end
// to end on simulated stereo matches along a repeated route: vehicle-frame path offsets,
// camera-frame labels through the mounting, noisy stereo measurements with gross outliers,
// RANSAC + weighted SVD, and the paper's path-following errors, for the public RANSAC
// settings against Noctua's defaults.
#ifndef NOCTUA_CLIENT_DEMO_COMMAND_H_
#define NOCTUA_CLIENT_DEMO_COMMAND_H_

#include <CLI/CLI.hpp>

#include "core/config/command_line.h"

namespace noctua {

// Registers the subcommand; `run` is set to the function main() calls when it was chosen.
void AddDemoCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_DEMO_COMMAND_H_
