#!/usr/bin/env bash
# One GPU measurement campaign (docs/gpu.md), run on the GPU machine after tools/gpu/build.sh:
#   tools/gpu/campaign.sh BUILD_DIR OUT_DIR [SECTIONS]
# SECTIONS (comma-separated, default parity,speed,nccl,serve): parity, speed, reference,
# memory, nccl, serve, stereo (reference: bench/reference/joint_step.py, PyTorch eager in
# float32 and under bf16 autocast, next to Noctua's C++ joint step, same batch and size;
# memory: the joint step's peak with activation recomputation, and the loader's pairs/s by
# itself; stereo: SGBM on the CPU against block matching on the GPU). Renders its own data
# (nothing large travels), writes logs and JSON into OUT_DIR (at most 8 files come back).
set -uo pipefail
build="$1"; out="$2"; sections="${3:-parity,speed,nccl,serve}"
bin="$build/bin"; bench="$build/bench"
export LD_LIBRARY_PATH="/opt/sys/usr/lib/x86_64-linux-gnu:${LD_LIBRARY_PATH:-}"
export NCCL_NVLS_ENABLE=0 TORCH_SYMM_MEM_DISABLE_MULTICAST=1 NVSHMEM_DISABLE_NVLS=1
work=/tmp/noctua-gpu; mkdir -p "$work" "$out"
has() { [[ ",$sections," == *",$1,"* ]]; }
log() { echo "== $(date +%T) $*"; }

world() {  # world NAME WIDTH HEIGHT: a small rendered world and its manifest
  local d="$work/$1"
  [ -f "$d/manifest.txt" ] && return 0
  cat > "$work/$1.json" <<EOC
{"synth": {"width": $2, "height": $3, "runs": 5, "frames": 40, "threads": 0, "world": {"use_photos": false},
           "schedule": {"first_repeat_hour": 19.0, "repeat_interval_hours": 2.0}},
 "data": {"pairs": {"train_pairs": 32, "test_pairs": 16, "query_runs": [1, 2, 3, 4],
                    "test_runs": [4]}}}
EOC
  "$bin/noctua" --config "$work/$1.json" --log-level warn synth --out "$d" &&
    "$bin/noctua" --config "$work/$1.json" --log-level warn data manifest --data "$d" \
      --out "$d/manifest.txt"
}

nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/card.txt"
if has parity; then
  log "parity (128 x 96)"; world small 128 96
  "$bench/gpu_check" --config "$work/small.json" --data "$work/small" \
    --manifest "$work/small/manifest.txt" --steps 5 --json "$out/parity.json" \
    --write-checkpoint "$work/joint-untrained.ckpt" --log-level warn 2>&1 | tee "$out/parity.log"
  "$bench/gpu_check" --config "$work/small.json" --data "$work/small" --parity-tf32 \
    --manifest "$work/small/manifest.txt" --steps 5 --speed-methods featnet \
    --json "$out/parity-tf32.json" --log-level warn 2>&1 | tee "$out/parity-tf32.log"
  # bf16 autocast on the device against float32 on the CPU: the size of the bf16 error.
  "$bench/gpu_check" --config "$work/small.json" --data "$work/small" --set train.precision=bf16 \
    --manifest "$work/small/manifest.txt" --steps 5 --speed-methods featnet \
    --json "$out/parity-bf16.json" --log-level warn 2>&1 | tee "$out/parity-bf16.log"
fi
if has speed; then
  log "speed (512 x 384)"; world large 512 384
  for b in 2 4; do
    "$bench/gpu_check" --config "$work/large.json" --data "$work/large" \
      --manifest "$work/large/manifest.txt" --batch "$b" --steps 10 --skip-parity \
      --speed-methods "$([ "$b" = 2 ] && echo all || echo joint)" --naive-matcher \
      --json "$out/speed-b$b.json" --log-level warn 2>&1 | tee -a "$out/speed.log"
  done
fi
if has reference; then
  log "reference: PyTorch eager vs Noctua's C++ joint step (512 x 384, batch 2)"; world large 512 384
  "$bench/gpu_check" --config "$work/large.json" --data "$work/large" \
    --manifest "$work/large/manifest.txt" --batch 2 --steps 10 --skip-parity \
    --speed-methods joint --naive-matcher --json "$out/reference-noctua.json" --log-level warn 2>&1 |
    tee "$out/reference.log"
  "$bench/gpu_check" --config "$work/large.json" --data "$work/large" \
    --manifest "$work/large/manifest.txt" --batch 2 --steps 10 --skip-parity \
    --set train.precision=bf16 --speed-methods joint,featnet,transnet \
    --json "$out/reference-noctua-bf16.json" --log-level warn 2>&1 | tee -a "$out/reference.log"
  # none: float32; bf16: autocast over networks and matching; bf16-nets: Noctua's bf16 rules.
  # --host-inputs: the batch starts on the host each step, as Noctua's loader delivers it.
  for amp in none bf16 bf16-nets; do
    python3 "$(dirname "$0")/../../bench/reference/joint_step.py" --device cuda --width 512 \
      --height 384 --batch 2 --steps 10 --warmup 3 --amp "$amp" --host-inputs \
      --json "$out/reference-eager-$amp.json" 2>&1 | tail -n 4 | tee -a "$out/reference.log"
  done
fi
if has memory; then
  log "memory: activation recomputation (512 x 384, batch 2), and the loader alone"; world large 512 384
  for r in decoders all; do
    "$bench/gpu_check" --config "$work/large.json" --data "$work/large" \
      --manifest "$work/large/manifest.txt" --batch 2 --steps 5 --skip-parity \
      --set models.recompute=$r --speed-methods joint \
      --json "$out/memory-$r.json" --log-level warn 2>&1 | tee -a "$out/memory.log"
  done
  "$bench/gpu_check" --config "$work/large.json" --data "$work/large" \
    --manifest "$work/large/manifest.txt" --batch 2 --steps 5 --skip-parity \
    --set models.recompute=all --set train.precision=bf16 --speed-methods joint \
    --loader-workers 1,2,4,8,16 --json "$out/memory-all-bf16.json" --log-level warn 2>&1 |
    tee -a "$out/memory.log"
fi
if has stereo; then
  log "stereo: SGBM (CPU) against block matching (GPU), 512 x 384"; world large 512 384
  "$bench/stereo_bench" --device cuda:0 --json "$out/stereo.json" 2>&1 |
    tee "$out/stereo.log"
fi
if has nccl; then
  log "NCCL world size 1 through the coordinator"; world small 128 96
  s="$work/nccl"; rm -rf "$s"; mkdir -p "$s"
  "$bin/noctua-coordinator" --listen 127.0.0.1:0 --port-file "$s/port" --state-dir "$s/state" \
    > "$s/coordinator.log" 2>&1 & cpid=$!
  for _ in $(seq 100); do [ -s "$s/port" ] && [ -s "$s/state/token" ] && break; sleep 0.1; done
  J=("$bin/noctua" --config "$work/small.json" --set train.batch_size=4 --set train.epochs=1
     job --coordinator "127.0.0.1:$(cat "$s/port")" --token-file "$s/state/token")
  job=$("${J[@]}" submit --model joint --data "$work/small" --samples 16 --checkpoint-dir "$s/ck" \
          --min-workers 1)
  "$bin/noctua-worker" --coordinator "127.0.0.1:$(cat "$s/port")" --token-file "$s/state/token" \
    --job "$job" --name gpu0 --device cuda:0 > "$s/worker.log" 2>&1 & wpid=$!
  timeout 300 "${J[@]}" watch "$job" 2>&1 | tail -n 5 | tee "$out/nccl.log"
  "${J[@]}" status "$job" >> "$out/nccl.log" 2>&1
  grep -iE "nccl|round|error|finished" "$s/worker.log" | head -n 20 >> "$out/nccl.log"
  kill -TERM "$wpid" "$cpid" 2>/dev/null; wait "$wpid" "$cpid" 2>/dev/null
fi
if has serve; then
  log "LocalizePair on the GPU (512 x 384)"; world large 512 384
  [ -f "$work/joint-untrained.ckpt" ] || "$bench/gpu_check" --config "$work/large.json" \
    --data "$work/large" --manifest "$work/large/manifest.txt" --skip-parity --steps 1 \
    --write-checkpoint "$work/joint-untrained.ckpt" --log-level warn > /dev/null 2>&1
  p="$work/pair"; mkdir -p "$p"
  cp "$work/large/calibration.json" "$p/"
  cp "$work/large/run_000000/images/left/000010.png" "$p/source_left.png"
  cp "$work/large/run_000000/images/right/000010.png" "$p/source_right.png"
  cp "$work/large/run_000003/images/left/000010.png" "$p/target_left.png"
  cp "$work/large/run_000003/images/right/000010.png" "$p/target_right.png"
  # The 2026-12-14 configuration (SGBM on the CPU, float32, PNG), then each step towards the
  # 10 ms target: raw pixels, block matching on the GPU, bf16 networks.
  load() {  # load TAG CLIENTS [extra args]
    local tag="$1" c="$2"; shift 2
    echo "-- serve $tag clients $c" | tee -a "$out/serve.log"
    "$bench/localize_load_bench" --pair-dir "$p" --method joint --clients "$c" --seconds 6 \
      --workers 2 --server-arg=--checkpoint "--server-arg=$work/joint-untrained.ckpt" \
      --server-arg=--device --server-arg=cuda:0 "$@" 2>&1 | tee -a "$out/serve.log"
  }
  load sgbm-png 1
  load sgbm-raw 1 --raw
  load bm-raw 1 --raw --set inference.disparity=block-matching
  load bm-raw-bf16 1 --raw --set inference.disparity=block-matching --set inference.precision=bf16
  load bm-raw-bf16 4 --raw --set inference.disparity=block-matching --set inference.precision=bf16
  load sgbm-png 4
  "$bin/noctua-localizer" --listen 127.0.0.1:0 --port-file "$work/loc.port" --method joint \
    --checkpoint "$work/joint-untrained.ckpt" --device cuda:0 --set inference.disparity=block-matching \
    --set inference.precision=bf16 > "$work/loc.log" 2>&1 & lpid=$!
  for _ in $(seq 300); do [ -s "$work/loc.port" ] && break; sleep 0.1; done
  for _ in 1 2 3 4 5 6; do
    "$bin/noctua" localize --server "127.0.0.1:$(cat "$work/loc.port")" --wait 120 --json \
      --source-left "$p/source_left.png" --source-right "$p/source_right.png" \
      --target-left "$p/target_left.png" --target-right "$p/target_right.png" \
      --calib "$p/calibration.json" 2>&1 | tail -n 1 >> "$out/serve-stages.jsonl"
  done
  kill -TERM "$lpid"; wait "$lpid" 2>/dev/null
fi
log "done"
