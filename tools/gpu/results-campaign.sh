#!/usr/bin/env bash
# The GPU scale of docs/results.md on the GPU machine, resumable across device calls:
#
#   tools/gpu/results-campaign.sh OUT_DIR [DEADLINE_S] [CHECKS]
#
# Each call builds what is missing on this machine (tools/gpu/build.sh), runs the given
# tools/gpu/campaign.sh sections once per machine (CHECKS, comma-separated, e.g.
# parity,reference; "-" for none), then continues tools/results/run.sh --scale gpu (render,
# train, evaluate, figures, report) until DEADLINE_S seconds after the call started (default
# 540), and packs what exists into OUT_DIR: results.tgz (configs, logs, training logs,
# evaluations, figures, report), checks.tgz (the campaign sections' logs and JSON) and
# progress.txt. The next call on the same warm machine
# continues where this one stopped; a fresh machine starts over. Trained checkpoints stay on
# the machine (they are too large to come back).
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="$1"; deadline="${2:-540}"; checks="${3:--}"
t0=$(date +%s)
build=/root/build-gpu res=/root/results-gpu
mkdir -p "$out"
elapsed() { echo $(( $(date +%s) - t0 )); }
{
  echo "== $(date +%T) card: $(nvidia-smi --query-gpu=name,memory.total --format=csv,noheader)"
  if [ ! -x "$build/bin/noctua" ] || [ ! -x "$build/bench/gpu_check" ]; then
    echo "== building"
    bash "$root/tools/gpu/build.sh" "$build" noctua gpu_check 2>&1 | tail -n 3
  fi
  export LD_LIBRARY_PATH="/opt/sys/usr/lib/x86_64-linux-gnu:${LD_LIBRARY_PATH:-}"
  export NCCL_NVLS_ENABLE=0
  if [ "$checks" != "-" ] && [ ! -f /root/checks.done ]; then
    echo "== $(date +%T) [$(elapsed) s] campaign sections $checks"
    bash "$root/tools/gpu/campaign.sh" "$build" /root/checks "$checks" 2>&1 | tail -n 40
    touch /root/checks.done
  fi
  left=$(( deadline - $(elapsed) - 25 ))
  echo "== $(date +%T) [$(elapsed) s] results: ${left} s left"
  NOCTUA_BIN="$build/bin" bash "$root/tools/results/run.sh" --scale gpu --out "$res" \
    --device cuda:0 --jobs "${NOCTUA_RESULTS_JOBS:-4}" --deadline-s "$left" \
    ${NOCTUA_RESULTS_STEPS:+--steps "$NOCTUA_RESULTS_STEPS"} \
    --phases data,train,eval,figures,report 2>&1
  echo "== $(date +%T) [$(elapsed) s] packing"
  for m in "$res"/train/*/; do
    n=$(basename "$m"); tail -n 2 "$res/logs/train-$n.log" 2>/dev/null | sed "s/^/$n: /"
  done
  nvidia-smi --query-gpu=memory.used,utilization.gpu --format=csv,noheader
} > "$out/progress.txt" 2>&1
tar -C "$res" -czf "$out/results.tgz" --exclude='*.ckpt' --exclude='world-*' --exclude='cache-*' \
  . 2>/dev/null
[ -d /root/checks ] && tar -C /root/checks -czf "$out/checks.tgz" .
ls -la "$out" >> "$out/progress.txt"
tail -n 60 "$out/progress.txt"
