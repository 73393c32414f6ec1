#!/usr/bin/env bash
# The README's main command: installs what is missing, builds, and runs the main job on the
# built-in default (tools/main-job.sh: render, train on a coordinator + 2 workers, localize
# through the RPC).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736
"$root/tools/build.sh"
exec "$root/tools/main-job.sh" "$@"
