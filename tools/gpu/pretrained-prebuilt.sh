#!/usr/bin/env bash
# LocalizePair with the pretrained rows on the GPU, from the prebuilt binaries of
# tools/gpu/prebuild.sh (issue 20's GPU latency): for each row whose two weight files are
# carried in .gpu/ (aliked.ntf + aliked_lightglue.ntf, disk.ntf + disk_lightglue.ntf,
# xfeat.ntf + xfeat_lighterglue.ntf; each also as X.half.npz, below), bench/localize_service/localize_load_bench against
# noctua-localizer on the device: 1 and 4 clients, both phases (both frames in every request;
# the source registered once as a keyframe). The pair is .gpu/pair/ ({source,target}_{left,
# right}.png and calibration.json, as localize_load_bench reads them: a deep-night pair of the
# 512 x 384 world of docs/results.md).
#
#   tools/gpu/pretrained-prebuilt.sh OUT_DIR [SECONDS] [ROWS]
#
# ROWS: a comma list of the rows to measure (default: every row whose weights are there).
# OUT_DIR receives one report per row and client count, gpu.txt and summary.txt. The carry
# limit (64 MiB with the working tree) holds the archive and one row's weights with its
# LightGlue halved. A dry run here:
#   NOCTUA_RESULTS_DEVICE=cpu NOCTUA_PREBUILT_DIR=build tools/gpu/pretrained-prebuilt.sh /tmp/o 2
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="$1"; seconds="${2:-10}"; rows="${3:-}"
pre="${NOCTUA_PREBUILT_DIR:-/root/p}" device="${NOCTUA_RESULTS_DEVICE:-cuda:0}"
mkdir -p "$out"
. "$root/tools/gpu/prebuilt-env.sh"
prebuilt_unpack || exit 1
prebuilt_library_path || exit 1
# The weights, as carried (X.ntf or X.half.npz: prebuilt_weights in prebuilt-env.sh).
export NOCTUA_WEIGHTS_DIR="$pre/weights"
prebuilt_weights "$NOCTUA_WEIGHTS_DIR"
[ -f "$root/.gpu/pair/calibration.json" ] || { echo "no .gpu/pair/ to localize" >&2; exit 1; }
if [ "$device" != cpu ]; then
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$out/gpu.txt" 2>&1
fi
ran=0
for row in "aliked-lightglue aliked.ntf aliked_lightglue.ntf" \
           "disk-lightglue disk.ntf disk_lightglue.ntf" \
           "xfeat-lighterglue xfeat.ntf xfeat_lighterglue.ntf"; do
  read -r method net glue <<< "$row"
  [ -f "$NOCTUA_WEIGHTS_DIR/$net" ] && [ -f "$NOCTUA_WEIGHTS_DIR/$glue" ] || continue
  [ -z "$rows" ] || [[ ",$rows," == *",$method,"* ]] || continue
  for clients in 1 4; do
    report="$out/$method-clients$clients.txt"
    "$pre/bench/localize_load_bench" --pair-dir "$root/.gpu/pair" \
      --localizer "$pre/bin/noctua-localizer" --method "$method" --clients "$clients" \
      --seconds "$seconds" --workers 2 --server-arg=--device --server-arg="$device" \
      > "$report" 2>&1
    echo "$method, $clients client(s) on $device: exit $?" | tee -a "$out/summary.txt"
    ran=$((ran + 1))
  done
done
[ "$ran" -gt 0 ] || { echo "no pretrained weights in .gpu/ (see the header)" >&2; exit 1; }
