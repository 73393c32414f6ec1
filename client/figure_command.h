// `noctua figure`: the paper's Figure 4 for a few pairs of a manifest (core/train/figure.h):
// source, target, the transformed target, FeatNet's score and detector maps, the matches.
#ifndef NOCTUA_CLIENT_FIGURE_COMMAND_H_
#define NOCTUA_CLIENT_FIGURE_COMMAND_H_

#include <functional>

#include <CLI/CLI.hpp>

#include "core/config/command_line.h"

namespace noctua {

void AddFigureCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_FIGURE_COMMAND_H_
