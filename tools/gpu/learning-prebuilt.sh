#!/usr/bin/env bash
# Learning curves on the GPU from the prebuilt binaries (tools/gpu/prebuild.sh): FeatNet and
# the joint model train side by side, from the same seed, on the first TRAIN_PAIRS training
# pairs of the GPU-scale world A, and every EVAL_EVERY steps localize the first 32 of those
# pairs and the first VAL_PAIRS held-out test pairs with the inference of `noctua eval`
# (bench/train/learning_curve), the held-out ones also with RANSAC weighing every match alike
# and by ZNCC alone (inference.match_weights), with each loss term's gradient per network part.
# The world is the one the first call of tools/gpu/results-prebuilt.sh rendered on the same
# warm machine.
#
#   tools/gpu/learning-prebuilt.sh OUT_DIR [SECONDS] [STEPS] [TRAIN_PAIRS] [EVAL_EVERY] [VAL_PAIRS]
#     defaults 480 s, 3000 steps, 4000 pairs, every 200 steps, 64 held-out pairs
#
# OUT_DIR receives curve-METHOD.jsonl (one JSON line per step and per evaluation) and
# curve-METHOD.log; each run stops at SECONDS or STEPS, whichever comes first, keeping every
# line written so far. On a machine without a GPU, NOCTUA_RESULTS_DEVICE=cpu with
# NOCTUA_PREBUILT_DIR and NOCTUA_RESULTS_DIR pointing at a build and a results directory runs
# the same sequence as a dry run.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="$1"; seconds="${2:-480}"; steps="${3:-3000}"; pairs="${4:-4000}"; every="${5:-200}"
val="${6:-64}"
pre="${NOCTUA_PREBUILT_DIR:-/root/p}" res="${NOCTUA_RESULTS_DIR:-/root/results-gpu}"
device="${NOCTUA_RESULTS_DEVICE:-cuda:0}"
mkdir -p "$out"
world="$res/world-A"
bench="$pre/bench/learning_curve"
. "$root/tools/gpu/prebuilt-env.sh"
prebuilt_unpack || exit 1
[ -x "$bench" ] || { echo "learning-prebuilt: no $bench (tools/gpu/prebuild.sh)" >&2; exit 1; }
[ -f "$world/manifest.txt" ] ||
  { echo "learning-prebuilt: no $world (the first call of results-prebuilt.sh renders it)" >&2; exit 1; }
prebuilt_library_path || exit 1
for m in featnet joint; do
  rm -f "$out/curve-$m.jsonl"
  timeout --signal=TERM --kill-after=10 "$seconds" "$bench" --config "$res/config-A.json" \
    --data "$world" --manifest "$world/manifest.txt" --method "$m" --train-pairs "$pairs" \
    --train-eval-pairs 32 --val-pairs "$val" --steps "$steps" --eval-every "$every" \
    --eval-match-weights uniform zncc --diagnose --device "$device" \
    --json "$out/curve-$m.jsonl" > "$out/curve-$m.log" 2>&1 &
done
wait
for m in featnet joint; do
  echo "== $m"
  grep -E '^eval step|match weights|rror' "$out/curve-$m.log" | tail -n 12
done
