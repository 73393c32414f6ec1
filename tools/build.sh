#!/usr/bin/env bash
# Configures and builds Noctua into build/ (or $NOCTUA_BUILD_DIR), installing the Debian
# dependencies first if any are missing. The build type is Quick (-O1, no debug info: the
# tests, CI and the demo; CMakeLists.txt says why) unless $NOCTUA_BUILD_TYPE or an argument
# names another. Extra arguments go to CMake, e.g.
#   tools/build.sh -DCMAKE_BUILD_TYPE=RelWithDebInfo
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${NOCTUA_BUILD_DIR:-$root/build}"
jobs="${NOCTUA_JOBS:-$(nproc)}"

"$root/tools/install-deps.sh"
export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE="${NOCTUA_BUILD_TYPE:-Quick}" "$@"
ninja -C "$build" -j "$jobs"
