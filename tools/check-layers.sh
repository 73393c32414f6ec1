#!/usr/bin/env bash
# Fails when a module includes one above it (docs/design.md, "Modules and who may use whom"):
#   core/ (the library)        includes no rpc/, proto/, server/, worker/, client/ header and no
#                              generated protobuf one (noctua/v1/, grpc/health/);
#   proto/                     no rpc/, server/, worker/, client/;
#   rpc/                       no proto/, server/, worker/, client/ nor generated protobuf;
#   server/, worker/, client/  none of each other's;
#   core/localize/             not the renderer (core/data/synth/): localization and
#                              evaluation run on real data too; not the trainer (core/train/):
#                              the networks and their inference are core/inference's;
#   core/inference/            not the trainer nor localization (core/train/, core/localize/).
# Run by tools/test.sh; prints every offending line.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bad=0
check() {  # check DIR PATTERN WHY
  local hits
  hits="$(grep -rnE --include='*.h' --include='*.cc' "^#include \"($2)" "$1" || true)"
  if [ -n "$hits" ]; then
    echo "check-layers: $1 must not include $3:" >&2
    echo "$hits" >&2
    bad=1
  fi
}
check core   'rpc/|proto/|server/|worker/|client/|noctua/v1/|grpc/health/' "rpc/, proto/, server/, worker/, client/ or generated protobuf headers"
check proto  'rpc/|server/|worker/|client/' "rpc/, server/, worker/ or client/"
check rpc    'proto/|server/|worker/|client/|noctua/v1/|grpc/health/' "proto/, server/, worker/, client/ or generated protobuf headers"
check server 'worker/|client/' "worker/ or client/"
check worker 'server/|client/' "server/ or client/"
check client 'server/|worker/' "server/ or worker/"
check core/localize 'core/data/synth/' "the renderer (core/data/synth/)"
check core/localize 'core/train/' "the trainer (core/train/)"
check core/inference 'core/train/|core/localize/' "the trainer or localization (core/train/, core/localize/)"
[ "$bad" = 0 ] && echo "check-layers: every include points down"
exit "$bad"
