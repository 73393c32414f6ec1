#!/usr/bin/env bash
# One GPU measurement campaign (docs/gpu.md), run on the GPU machine after tools/gpu/build.sh
# or on the unpacked archive of tools/gpu/prebuild.sh:
#   tools/gpu/campaign.sh BUILD_DIR OUT_DIR [SECTIONS]
# BUILD_DIR holds bin/ and bench/ (and lib/, for a prebuilt archive). SECTIONS run in the
# order given (comma-separated, default parity,speed,nccl,serve):
#   parity       every learned mode, CPU against GPU, full float32 (TF32 off), 128 x 96
#   parity-tf32  the same with PyTorch's default TF32 convolutions
#   parity-bf16  train.precision=bf16 on the GPU against float32 on the CPU
#   speed        the training step of every mode at 512 x 384, chunked and naive matcher
#   reference    bench/reference/joint_step.py (PyTorch eager, float32 and bf16 autocast) next to
#                Noctua's C++ joint step (float32, bf16), same batch, size and card
#   reference-more  the eager step under Noctua's bf16 rules; Noctua with the naive matcher
#   memory       the joint step's peak with all activations recomputed (float32, bf16); the
#                loader's pairs/s alone
#   memory-decoders  the peak with only FeatNet's decoders recomputed
#   stereo       SGBM on the CPU against block matching on the GPU
#   nccl         world size 1 through the coordinator
#   serve        LocalizePair latency, 1 and 4 clients: raw pixels, block matching on the GPU,
#                bf16 networks; the stages of single requests
#   serve-more   the same with float32 networks, then with SGBM on the CPU
#   serve-png    the 2026-12-14 configuration (PNG, SGBM on the CPU) for comparison
# NOCTUA_CAMPAIGN_SECONDS bounds the whole run: a command that would start past it is skipped
# and a running one is cut at it, so a short device call still returns what it measured.
# Renders its own data (nothing large travels) and writes logs and JSON into OUT_DIR.
# For a dry run of the script itself on a machine without a GPU: NOCTUA_CAMPAIGN_DEVICE=cpu
# and NOCTUA_CAMPAIGN_LARGE=128x96 (the "512 x 384" world's size).
set -uo pipefail
build="$1"; out="$2"; sections="${3:-parity,speed,nccl,serve}"
bin="$build/bin"; bench="$build/bench"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
torch_lib="$(python3 -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')"
export LD_LIBRARY_PATH="$build/lib:/opt/sys/usr/lib/x86_64-linux-gnu:$torch_lib:${LD_LIBRARY_PATH:-}"
export NCCL_NVLS_ENABLE=0 TORCH_SYMM_MEM_DISABLE_MULTICAST=1 NVSHMEM_DISABLE_NVLS=1
work=/tmp/noctua-gpu; mkdir -p "$work" "$out"
dev="${NOCTUA_CAMPAIGN_DEVICE:-cuda:0}"
large="${NOCTUA_CAMPAIGN_LARGE:-512x384}"; lw="${large%x*}"; lh="${large#*x}"
deadline=$(( $(date +%s) + ${NOCTUA_CAMPAIGN_SECONDS:-86400} ))
log() { echo "== $(date +%T) $*"; }

# bounded CMD...: runs CMD with what is left of the campaign's time, or skips it.
bounded() {
  local left=$(( deadline - $(date +%s) ))
  if [ "$left" -lt 5 ]; then echo "campaign: out of time, skipped: $*"; return 124; fi
  timeout --signal=TERM --kill-after=3 "$left" "$@"
}

world() {  # world NAME WIDTH HEIGHT: a small rendered world (a day run, two night runs)
  local d="$work/$1"
  [ -f "$d/manifest.txt" ] && return 0
  cat > "$work/$1.json" <<EOC
{"synth": {"width": $2, "height": $3, "runs": 3, "frames": 12, "threads": 0, "world": {"use_photos": false},
           "schedule": {"first_repeat_hour": 21.0, "repeat_interval_hours": 2.0}},
 "data": {"pairs": {"train_pairs": 16, "test_pairs": 0, "query_runs": [1, 2]}}}
EOC
  bounded "$bin/noctua" --config "$work/$1.json" --log-level warn synth --out "$d" &&
    bounded "$bin/noctua" --config "$work/$1.json" --log-level warn data manifest --data "$d" \
      --out "$d/manifest.txt"
}

check() {  # check WORLD [gpu_check args]: gpu_check on a rendered world
  local w="$1"; shift
  bounded "$bench/gpu_check" --config "$work/$w.json" --data "$work/$w" \
    --manifest "$work/$w/manifest.txt" --device "$dev" --log-level warn "$@"
}

section_parity() {
  log "parity, float32 (128 x 96)"; world small 128 96
  check small --steps 2 --speed-methods featnet --json "$out/parity.json" \
    --write-checkpoint "$work/joint-untrained.ckpt" 2>&1 | tee "$out/parity.log"
}
section_parity-tf32() {
  log "parity, TF32 convolutions (128 x 96)"; world small 128 96
  check small --parity-tf32 --steps 2 --speed-methods featnet --json "$out/parity-tf32.json" \
    2>&1 | tee "$out/parity-tf32.log"
}
section_parity-bf16() {
  log "parity, bf16 on the GPU against float32 on the CPU (128 x 96)"; world small 128 96
  check small --set train.precision=bf16 --steps 2 --speed-methods featnet \
    --json "$out/parity-bf16.json" 2>&1 | tee "$out/parity-bf16.log"
}
section_speed() {
  log "speed (512 x 384)"; world large "$lw" "$lh"
  for b in 2 4; do
    check large --batch "$b" --steps 10 --skip-parity --naive-matcher \
      --speed-methods "$([ "$b" = 2 ] && echo all || echo joint)" \
      --json "$out/speed-b$b.json" 2>&1 | tee -a "$out/speed.log"
  done
}
section_reference() {
  log "reference: PyTorch eager vs Noctua's C++ joint step (512 x 384, batch 2)"
  world large "$lw" "$lh"
  check large --batch 2 --steps 6 --skip-parity --speed-methods joint \
    --json "$out/reference-noctua.json" 2>&1 | tee "$out/reference.log"
  check large --batch 2 --steps 6 --skip-parity --set train.precision=bf16 \
    --speed-methods joint --json "$out/reference-noctua-bf16.json" 2>&1 |
    tee -a "$out/reference.log"
  # none: float32; bf16: autocast over networks and matching.
  # --host-inputs: the batch starts on the host each step, as Noctua's loader delivers it.
  for amp in none bf16; do eager "$amp"; done
}
section_reference-more() {
  log "reference: Noctua's bf16 rules in eager PyTorch, Noctua with the naive matcher"
  world large "$lw" "$lh"
  eager bf16-nets
  check large --batch 2 --steps 6 --skip-parity --speed-methods joint --naive-matcher \
    --json "$out/reference-noctua-naive.json" 2>&1 | tee -a "$out/reference.log"
}
eager() {  # eager AMP: bench/reference/joint_step.py on the device
  bounded python3 "$here/../../bench/reference/joint_step.py" --device "$dev" --width "$lw" \
    --height "$lh" --batch 2 --steps 6 --warmup 2 --amp "$1" --host-inputs \
    --json "$out/reference-eager-$1.json" 2>&1 | tail -n 4 | tee -a "$out/reference.log"
}
section_memory() {
  log "memory: activation recomputation (512 x 384, batch 2); the loader alone"
  world large "$lw" "$lh"
  check large --batch 2 --steps 3 --skip-parity --set models.recompute=all \
    --speed-methods joint --json "$out/memory-all.json" 2>&1 | tee -a "$out/memory.log"
  check large --batch 2 --steps 3 --skip-parity --set models.recompute=all \
    --set train.precision=bf16 --speed-methods joint --loader-workers 4,16 \
    --json "$out/memory-all-bf16.json" 2>&1 | tee -a "$out/memory.log"
}
section_memory-decoders() {
  log "memory: recomputation of the FeatNet decoders only (512 x 384, batch 2)"
  world large "$lw" "$lh"
  check large --batch 2 --steps 3 --skip-parity --set models.recompute=decoders \
    --speed-methods joint --json "$out/memory-decoders.json" 2>&1 | tee -a "$out/memory.log"
}
section_stereo() {
  log "stereo: SGBM (CPU) against block matching (GPU), 512 x 384"
  bounded "$bench/stereo_bench" --device "$dev" --sizes "$large" --reps 30 --json "$out/stereo.json" 2>&1 |
    tee "$out/stereo.log"
}
section_nccl() {
  log "NCCL world size 1 through the coordinator"; world small 128 96
  local s="$work/nccl" cpid wpid job
  rm -rf "$s"; mkdir -p "$s"
  "$bin/noctua-coordinator" --listen 127.0.0.1:0 --port-file "$s/port" --state-dir "$s/state" \
    > "$s/coordinator.log" 2>&1 & cpid=$!
  for _ in $(seq 100); do [ -s "$s/port" ] && [ -s "$s/state/worker-token" ] && break; sleep 0.1; done
  local J=("$bin/noctua" --config "$work/small.json" --set train.batch_size=4 --set train.epochs=1
           job --coordinator "127.0.0.1:$(cat "$s/port")" --token-file "$s/state/token")
  job=$("${J[@]}" submit --model joint --data "$work/small" --samples 16 --checkpoint-dir "$s/ck" \
          --min-workers 1)
  "$bin/noctua-worker" --coordinator "127.0.0.1:$(cat "$s/port")" --token-file "$s/state/worker-token" \
    --job "$job" --name gpu0 --device "$dev" > "$s/worker.log" 2>&1 & wpid=$!
  bounded "${J[@]}" watch "$job" 2>&1 | tail -n 5 | tee "$out/nccl.log"
  "${J[@]}" status "$job" >> "$out/nccl.log" 2>&1
  grep -iE "nccl|round|error|finished" "$s/worker.log" | head -n 20 >> "$out/nccl.log"
  kill -TERM "$wpid" "$cpid" 2>/dev/null; wait "$wpid" "$cpid" 2>/dev/null
}

pair_dir() {  # the live and map stereo pairs of the serve sections, and a checkpoint
  world large "$lw" "$lh"
  [ -f "$work/joint-untrained.ckpt" ] || check large --skip-parity --steps 1 \
    --write-checkpoint "$work/joint-untrained.ckpt" > /dev/null 2>&1
  local p="$work/pair"; mkdir -p "$p"
  cp "$work/large/calibration.json" "$p/"
  cp "$work/large/run_000000/images/left/000006.png" "$p/source_left.png"
  cp "$work/large/run_000000/images/right/000006.png" "$p/source_right.png"
  cp "$work/large/run_000002/images/left/000006.png" "$p/target_left.png"
  cp "$work/large/run_000002/images/right/000006.png" "$p/target_right.png"
}
load() {  # load TAG CLIENTS [extra args]: one localize_load_bench run (inline, then keyframe)
  local tag="$1" c="$2"; shift 2
  echo "-- serve $tag clients $c" | tee -a "$out/serve.log"
  bounded "$bench/localize_load_bench" --pair-dir "$work/pair" --method joint --clients "$c" \
    --seconds 3 --workers 2 --localizer "$bin/noctua-localizer" \
    --server-arg=--checkpoint "--server-arg=$work/joint-untrained.ckpt" \
    --server-arg=--device "--server-arg=$dev" "$@" 2>&1 | tee -a "$out/serve.log"
}
section_serve() {
  log "LocalizePair on the GPU (512 x 384): raw pixels, block matching, bf16"; pair_dir
  local bm=(--raw --set inference.disparity=block-matching --set inference.precision=bf16)
  load bm-raw-bf16 1 "${bm[@]}"
  load bm-raw-bf16 4 "${bm[@]}"
  # The per-stage breakdown of single requests.
  local lpid p="$work/pair"
  rm -f "$work/loc.port"
  "$bin/noctua-localizer" --listen 127.0.0.1:0 --port-file "$work/loc.port" --method joint \
    --checkpoint "$work/joint-untrained.ckpt" --device "$dev" --set inference.disparity=block-matching \
    --set inference.precision=bf16 > "$work/loc.log" 2>&1 & lpid=$!
  for _ in $(seq 300); do [ -s "$work/loc.port" ] && break; sleep 0.1; done
  for _ in 1 2 3 4; do
    bounded "$bin/noctua" localize --server "127.0.0.1:$(cat "$work/loc.port")" --wait 60 --json \
      --source-left "$p/source_left.png" --source-right "$p/source_right.png" \
      --target-left "$p/target_left.png" --target-right "$p/target_right.png" \
      --calib "$p/calibration.json" 2>&1 | tail -n 1 >> "$out/serve-stages.jsonl"
  done
  kill -TERM "$lpid"; wait "$lpid" 2>/dev/null
}
section_serve-more() {
  log "LocalizePair: float32 networks, then SGBM on the CPU (raw pixels)"; pair_dir
  load bm-raw 1 --raw --set inference.disparity=block-matching
  load sgbm-raw 1 --raw
}
section_serve-png() {
  log "LocalizePair, the 2026-12-14 configuration (PNG, SGBM on the CPU, float32)"; pair_dir
  load sgbm-png 1
}

nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 |
  tee "$out/card.txt"
IFS=',' read -r -a wanted <<< "$sections"
for s in "${wanted[@]}"; do
  if ! declare -F "section_$s" > /dev/null; then echo "campaign: no section '$s'"; continue; fi
  "section_$s"
done
log "done"
