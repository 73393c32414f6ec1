#!/usr/bin/env bash
# The GPU scale of docs/results.md, plus the GPU checks of docs/performance.md, on the GPU
# machine, resumable across device calls:
#
#   tools/gpu/results-campaign.sh OUT_DIR [DEADLINE_S]
#
# Every call does what is not done yet on this machine, in this order, and stops DEADLINE_S
# seconds (default 570) after it started, packing what exists into OUT_DIR:
#   1. the CUDA build (tools/gpu/build.sh);
#   2. the worlds of tools/results/run.sh --scale gpu, while the float32 / TF32 / bf16 parity
#      runs of tools/gpu/campaign.sh (section parity) use the GPU;
#   3. the rows that need no pretrained FeatNet (featnet, joint, transnet-surf) on the GPU,
#      while the classical rows (surf, sift, orb) are evaluated on the CPU cores; then their
#      evaluations (so that one call alone yields rows of the table);
#   4. the eager-PyTorch reference against Noctua's step, alone on the GPU (section reference);
#   5. the rows trained in front of the FeatNet row, their evaluations, figures, report.
# OUT_DIR receives results.tgz (configs, logs, training logs, evaluations, figures, report),
# checks.tgz (the campaign sections' logs and JSON) and progress.txt. A later call on the same
# warm machine continues (trainings resume from their latest checkpoint); a fresh machine
# starts over. Checkpoints stay on the machine (too large to come back).
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="$1"; deadline="${2:-570}"
t0=$(date +%s)
build=/root/build-gpu res=/root/results-gpu checks=/root/checks
mkdir -p "$out" "$checks"
elapsed() { echo $(( $(date +%s) - t0 )); }
left() { echo $(( deadline - $(elapsed) - 30 )); }
log() { echo "== $(date +%T) [$(elapsed) s] $*"; }
R=(env NOCTUA_BIN="$build/bin" bash "$root/tools/results/run.sh" --scale gpu --out "$res"
   --device cuda:0 ${NOCTUA_RESULTS_STEPS:+--steps "$NOCTUA_RESULTS_STEPS"})
section() {  # section NAME: a campaign.sh section, once per machine
  [ -f "$checks/$1.done" ] && return 0
  log "campaign section $1"
  bash "$root/tools/gpu/campaign.sh" "$build" "$checks" "$1" > "$checks/$1.out" 2>&1 &&
    touch "$checks/$1.done"
  tail -n 12 "$checks/$1.out"
}
{
  log "card: $(nvidia-smi --query-gpu=name,memory.total --format=csv,noheader)"
  if [ ! -x "$build/bin/noctua" ] || [ ! -x "$build/bench/gpu_check" ]; then
    log "building"
    bash "$root/tools/gpu/build.sh" "$build" noctua gpu_check 2>&1 | tail -n 3
  fi
  export LD_LIBRARY_PATH="/opt/sys/usr/lib/x86_64-linux-gnu:${LD_LIBRARY_PATH:-}"
  export NCCL_NVLS_ENABLE=0
  "${R[@]}" --phases data --deadline-s "$(left)" & data=$!
  section parity
  wait "$data"
  "${R[@]}" --phases eval --only surf,sift,orb --jobs 4 --deadline-s "$(left)" \
    > "$res/logs/classical.out" 2>&1 & classical=$!
  "${R[@]}" --phases train --only featnet,joint,transnet-surf --jobs 3 --deadline-s "$(left)"
  "${R[@]}" --phases eval --only featnet,joint,transnet-surf --jobs 6 --deadline-s "$(left)"
  [ "$(left)" -gt 150 ] && section reference
  "${R[@]}" --phases train --jobs 5 --deadline-s "$(left)"
  wait "$classical"
  "${R[@]}" --phases eval,figures --jobs 6 --deadline-s "$(left)"
  "${R[@]}" --phases report
  log "packing"
  for m in "$res"/train/*/; do
    n=$(basename "$m"); tail -n 2 "$res/logs/train-$n.log" 2>/dev/null | sed "s/^/$n: /"
  done
  nvidia-smi --query-gpu=memory.used,utilization.gpu --format=csv,noheader
} > "$out/progress.txt" 2>&1
tar -C "$res" -czf "$out/results.tgz" --exclude='*.ckpt' --exclude='world-*/run_*' \
  --exclude='cache-*' . 2>/dev/null
tar -C "$checks" -czf "$out/checks.tgz" . 2>/dev/null
ls -la "$out" >> "$out/progress.txt"
tail -n 70 "$out/progress.txt"
