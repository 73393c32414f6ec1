#!/usr/bin/env bash
# A device call's whole command when the binaries were built here (tools/gpu/prebuild.sh):
#   tools/gpu/run-prebuilt.sh OUT SECONDS SECTIONS
# Unpacks .gpu/prebuilt.tar.xz into /root/p, runs tools/gpu/campaign.sh for at most SECONDS
# with its log in OUT/campaign.log, and keeps OUT/checks.tgz (every result file) up to date
# every few seconds, so that a call cut off by its time limit still returns what it measured.
# Three files come back: campaign.log, checks.tgz and, at most, a half-written snapshot.
set -uo pipefail
out="$1"; seconds="$2"; sections="$3"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
pre="${NOCTUA_PREBUILT_DIR:-/root/p}"; results="${NOCTUA_RESULTS_DIR:-/root/c}"
mkdir -p "$pre" "$results" "$out"
tar -C "$pre" -xJf "$root/.gpu/prebuilt.tar.xz" || { echo "run-prebuilt: cannot unpack" >&2; exit 1; }
snapshot() { tar -C "$results" -czf "$out/snapshot.tmp" . 2>/dev/null && mv -f "$out/snapshot.tmp" "$out/checks.tgz"; }
( while sleep 4; do snapshot; done ) & snapper=$!
NOCTUA_CAMPAIGN_SECONDS="$seconds" bash "$root/tools/gpu/campaign.sh" "$pre" "$results" "$sections" \
  2>&1 | tee "$out/campaign.log"
kill "$snapper" 2>/dev/null; wait "$snapper" 2>/dev/null
snapshot
