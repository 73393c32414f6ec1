#!/usr/bin/env bash
# Which image size learns more per minute on the GPU (issue 16, section 3)? From the prebuilt
# binaries (tools/gpu/prebuild.sh), one device call: world A of docs/results.md (seed 11, the
# photographs, the same schedule) with its first RUNS runs only, rendered at 512 x 384 and at
# 256 x 192; then FeatNet (ImageNet VGG16, batch 4, Adam 1e-4, seed 1: the GPU scale's
# settings) trained on each for TRAIN_S seconds, one after the other so that neither shares
# the card, validating on 48 held-out training-run pairs every 100 steps at 256 x 192 and
# every 25 at 512 x 384 (about as often in seconds). Each train_log.jsonl's validation lines
# give success against steps and seconds.
#
#   tools/gpu/sizes-prebuilt.sh OUT_DIR [DEADLINE_S] [TRAIN_S] [RUNS]   defaults 580, 170, 6
#
# OUT_DIR receives sizes.tgz (configs, logs, train_log.jsonl of both) and progress.txt. On a
# machine without a GPU, NOCTUA_RESULTS_DEVICE=cpu NOCTUA_PREBUILT_DIR=build
# NOCTUA_SIZES_SMALL=1 runs the same sequence at 128 x 96 / 64 x 48 as a dry run.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="$1"; deadline="${2:-580}"; train_s="${3:-170}"; runs="${4:-6}"
t0=$(date +%s)
pre="${NOCTUA_PREBUILT_DIR:-/root/p}" res="${NOCTUA_SIZES_DIR:-/root/sizes-gpu}"
device="${NOCTUA_RESULTS_DEVICE:-cuda:0}"
mkdir -p "$out" "$res/logs"
. "$root/tools/gpu/prebuilt-env.sh"
elapsed() { echo $(( $(date +%s) - t0 )); }
log() { echo "== $(date +%T) [$(elapsed) s] $*"; }
sizes=("512 384 25" "256 192 100")
frames=300 pairs=4000
if [ -n "${NOCTUA_SIZES_SMALL:-}" ]; then sizes=("128 96 2" "64 48 2") frames=40 pairs=48; fi

{
  prebuilt_unpack || exit 1
  prebuilt_photos
  [ "$device" != cpu ] && log "card: $(nvidia-smi --query-gpu=name,memory.total --format=csv,noheader)"
  prebuilt_library_path || exit 1
  vgg="$(prebuilt_vgg "$res")"
  [ -n "$vgg" ] && log "VGG16: ImageNet ($vgg)"
  opencv_dir=/usr/share/doc/opencv-doc/examples/data skimage_dir=/usr/lib/python3/dist-packages/skimage/data
  if [ ! -d "$opencv_dir" ] && [ -d /opt/sys/photos/opencv ]; then
    opencv_dir=/opt/sys/photos/opencv skimage_dir=/opt/sys/photos/skimage
  fi
  photos=true; [ -d "$opencv_dir" ] || { photos=false; log "no photographs: a procedural world"; }
  models=""; [ -n "$vgg" ] && models=", \"models\": {\"vgg\": {\"weights\": \"$vgg\"}}"

  # Render both sizes at once (the CPU cores), then train one after the other (the card).
  for s in "${sizes[@]}"; do
    read -r w h every <<< "$s"
    d="$res/$w"; mkdir -p "$d"
    # The results' world A (tools/results/run.sh), with its first $runs runs: the teach run at
    # 11:00 and repeats every 45 min from 17:00.
    cat > "$d/config.json" <<JSON
{
  "synth": {"width": $w, "height": $h, "runs": $runs, "frames": $frames, "seed": 11,
            "write_depth": false, "world": {"use_photos": $photos, "opencv_data_dir": "$opencv_dir",
                      "skimage_data_dir": "$skimage_dir"},
            "schedule": {"first_repeat_hour": 17.0, "repeat_interval_hours": 0.75}},
  "data": {"pairs": {"train_pairs": $pairs, "test_pairs": 8, "seed": 1,
                     "query_runs": [$(seq -s, 1 $((runs - 1)))], "test_runs": [$((runs - 1))]},
           "loader": {"workers": 4, "disparity_cache": "$d/cache"}},
  "train": {"batch_size": 4, "learning_rate": 1e-4, "seed": 1, "epochs": 1000}$models
}
JSON
    if [ ! -f "$d/world/manifest.txt" ]; then
      ( "$pre/bin/noctua" --config "$d/config.json" synth --out "$d/world" > "$res/logs/synth-$w.log" 2>&1 &&
        "$pre/bin/noctua" --config "$d/config.json" data manifest --data "$d/world" \
          --out "$d/world/manifest.tmp" > "$res/logs/manifest-$w.log" 2>&1 &&
        mv "$d/world/manifest.tmp" "$d/world/manifest.txt" ) &
    fi
  done
  wait
  for s in "${sizes[@]}"; do
    read -r w h every <<< "$s"
    log "world $w x $h: $(tail -n 1 "$res/logs/synth-$w.log" 2>/dev/null)"
  done
  for s in "${sizes[@]}"; do
    read -r w h every <<< "$s"
    d="$res/$w"
    [ -f "$d/world/manifest.txt" ] || { log "no world at $w x $h"; continue; }
    [ -f "$d/train/featnet.ckpt" ] && { log "$w x $h: trained already"; continue; }
    left=$(( deadline - $(elapsed) - 30 ))
    t=$(( train_s < left - 40 ? train_s : left - 40 ))
    [ "$t" -ge 30 ] || { log "no time left to train at $w x $h"; continue; }
    log "training FeatNet at $w x $h for $t s (validation every $every steps)"
    timeout --signal=TERM --kill-after=10 $(( t + 40 )) "$pre/bin/noctua" --config "$d/config.json" \
      train --local --method featnet --data "$d/world" --manifest "$d/world/manifest.txt" \
      --out "$d/train" --device "$device" --max-seconds "$t" --checkpoint-every 100000 \
      --validate-every "$every" --validation-pairs 48 --log-every 20 > "$res/logs/train-$w.log" 2>&1
    log "$w x $h: $(grep -c '"validation"' "$d/train/train_log.jsonl" 2>/dev/null) validations; $(tail -n 2 "$res/logs/train-$w.log" | head -n 1)"
    grep -o '"step":[0-9]*,"validation":{[^}]*"success_rate":[0-9.e-]*' "$d/train/train_log.jsonl" 2>/dev/null |
      sed -E 's/.*"step":([0-9]+).*"success_rate":([0-9.e-]+)/  step \1 success \2/' | tail -n 8
  done
  [ "$device" != cpu ] && nvidia-smi --query-gpu=memory.used,utilization.gpu --format=csv,noheader
  log "packing"
} > "$out/progress.txt" 2>&1
tar -C "$res" -czf "$out/sizes.tgz" --exclude='*.ckpt' --exclude='*.ntf' --exclude='world' \
  --exclude='cache' . 2>/dev/null
ls -la "$out" >> "$out/progress.txt"
tail -n 40 "$out/progress.txt"
