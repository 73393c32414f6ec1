#!/usr/bin/env bash
# Trains and evaluates every row of the paper's Table 1 on rendered worlds (docs/results.md):
#
#   tools/results/run.sh --scale smoke|small|gpu --out DIR [--device cpu|cuda:0]
#       [--phases data,train,eval,figures,report] [--jobs N] [--steps S] [--deadline-s T]
#       [--only METHOD,...] [--eval-pairs N] [--train-seconds S] [--vgg-weights FILE]
#
# World A (seed 11) supplies the training pairs and its own held-out test runs; world B
# (seed 29, procedural textures only, LED street lamps, other densities and sky) is never
# trained on or used to choose anything: it is only evaluated, for the generalization rows.
# Scales (fixed; docs/results.md says why):
#   smoke  64 x 48, a few steps per method: the pipeline check CI runs (a few minutes)
#   small  128 x 96, 3,000 training pairs, 160 steps of batch 2 per trained stage, the first
#          120 of 240 test pairs per world evaluated (about 2 hours on 2 cores)
#   gpu    256 x 192, 20,000 training pairs, the first 400 of 4,000 (A) and 1,000 (B) test
#          pairs evaluated, batch 4; each trained stage runs for --train-seconds (a GPU lease's
#          share; default 300 s) rather than a step count
# Phases skip what is already done (a finished checkpoint, an evaluation's JSON) and a
# training continues from its latest checkpoint, so an interrupted run picks up where it
# stopped. --deadline-s stops everything T seconds after the start (trainings resume later).
# --jobs N runs up to N trainings or evaluations at once (one GPU is shared well by a few).
# --only restricts training and evaluation to the listed methods (to run phases side by side).
# --eval-pairs N evaluates the first N test pairs of each world (the manifest's order is
# random), for a scale whose full test split does not fit the time at hand.
# --train-seconds S gives every trained stage a wall-clock budget (noctua train --max-seconds):
# it ends after the step that passes S and writes its checkpoint (0: steps only).
# --vgg-weights FILE: ImageNet VGG16 (tools/fetch_vgg16.sh; default $NOCTUA_VGG16_WEIGHTS) for
# the loss network and the FeatNet encoder's start; without it both use the seeded fallback.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
bin="${NOCTUA_BIN:-$root/build/bin}"
scale="" out="" device=cpu phases="data,train,eval,figures,report" jobs=1 steps="" deadline=0
only="" eval_pairs="" train_seconds="" vgg_weights="${NOCTUA_VGG16_WEIGHTS:-}"
while [ $# -gt 0 ]; do
  case "$1" in
    --scale) scale="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --device) device="$2"; shift 2 ;;
    --phases) phases="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --steps) steps="$2"; shift 2 ;;
    --deadline-s) deadline="$2"; shift 2 ;;
    --only) only="$2"; shift 2 ;;
    --eval-pairs) eval_pairs="$2"; shift 2 ;;
    --train-seconds) train_seconds="$2"; shift 2 ;;
    --vgg-weights) vgg_weights="$2"; shift 2 ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) echo "results: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
[ -n "$out" ] || { echo "results: --out DIR is required" >&2; exit 2; }
[ -x "$bin/noctua" ] || { echo "results: $bin/noctua is missing (run tools/build.sh)" >&2; exit 1; }
export MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736
t0=$(date +%s)

# --- The scales -------------------------------------------------------------------------
# A: teach at 11:00 local solar time, repeats every 45 min from 17:00 to 05:00 (day, dusk,
# night, deep night and back). Test runs 2, 4, 6, 11, 16 = 17:45, 19:15, 20:45, 00:30, 04:15.
# B: its own seed and look; repeats every 90 min from 17:20; every repeat run is a test run.
a_runs=18 a_first=17.0 a_step=0.75 a_test="2,4,6,11,16"
b_runs=9 b_first=17.333 b_step=1.5
photos=true val_pairs=16 ckpt_every=50 loader_workers=2 train_extra="" def_eval_pairs=0
def_train_seconds=0 validate_every=0
case "$scale" in
  smoke) w=64 h=48 a_runs=8 a_first=17.0 a_step=1.75 a_test="1,2,4" a_frames=40 b_runs=4 b_frames=30
         train_pairs=48 test_pairs=8 b_test_pairs=4 batch=2 lr=1e-4 def_steps=2 val_pairs=4
         # 12 keypoints a 64 x 48 image: loose outlier rejection so that the pose and keypoint
         # losses (and their backward pass) run in the plumbing check too.
         # One step of TransNet warm-up, one of the stage's losses: both paths run.
         train_extra=', "outlier_tolerance": 1000.0, "min_inliers": 3, "transnet_warmup_steps": 1' ;;
  small) w=128 h=96 a_frames=250 b_frames=150 train_pairs=3000 test_pairs=240 b_test_pairs=240
         batch=2 lr=1e-4 def_steps=160 def_eval_pairs=120
         train_extra=', "transnet_warmup_steps": 40' ;;  # a quarter of the stage
  gpu)   w=256 h=192 a_frames=300 b_frames=150 train_pairs=20000 test_pairs=4000 b_test_pairs=1000
         batch=4 lr=1e-4 def_steps=100000 def_train_seconds=300 def_eval_pairs=400
         ckpt_every=200 loader_workers=4 val_pairs=48 validate_every=250 ;;
  *) echo "results: --scale must be smoke, small or gpu" >&2; exit 2 ;;
esac
steps="${steps:-$def_steps}"
train_seconds="${train_seconds:-$def_train_seconds}"
eval_pairs="${eval_pairs:-$def_eval_pairs}"
# World A's photographs come from Debian's opencv-doc and python3-skimage, or on the GPU
# machine from the bundle (tools/gpu/make-bundle.sh); without them it would render with the
# procedural textures only, which the log says (docs/results.md records which was used).
opencv_dir=/usr/share/doc/opencv-doc/examples/data
skimage_dir=/usr/lib/python3/dist-packages/skimage/data
if [ ! -d "$opencv_dir" ] && [ -d /opt/sys/photos/opencv ]; then
  opencv_dir=/opt/sys/photos/opencv skimage_dir=/opt/sys/photos/skimage
fi
[ -d "$opencv_dir" ] || { photos=false; echo "results: no texture photographs: world A is procedural" >&2; }
models_json=""
if [ -n "$vgg_weights" ]; then
  [ -f "$vgg_weights" ] || { echo "results: --vgg-weights $vgg_weights does not exist" >&2; exit 2; }
  models_json=", \"models\": {\"vgg\": {\"weights\": \"$(cd "$(dirname "$vgg_weights")" && pwd)/$(basename "$vgg_weights")\"}}"
  echo "results: ImageNet VGG16 from $vgg_weights"
else
  echo "results: no --vgg-weights: the loss network and FeatNet's encoder start from seeded random weights" >&2
fi
seq_csv() { seq -s, "$1" "$2"; }

mkdir -p "$out"/{logs,train,eval,figures}
out="$(cd "$out" && pwd)"
has() { [[ ",$phases," == *",$1,"* ]]; }
wanted() { [ -z "$only" ] || [[ ",$only," == *",$1,"* ]]; }
log() { echo "== $(date +%T) [$(( $(date +%s) - t0 )) s] $*"; }
left() { [ "$deadline" -gt 0 ] && echo $(( deadline - ($(date +%s) - t0) )) || echo 999999; }

# spawn NAME CMD...: runs CMD in the background (at most $jobs at once), killed at the
# deadline; its output goes to logs/NAME.log and its exit status to logs/NAME.rc.
spawned=()
spawn() {
  local name="$1"; shift
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
  local l; l=$(left)
  if [ "$l" -le 5 ]; then log "deadline reached: not starting $name"; return 0; fi
  log "start $name"
  rm -f "$out/logs/$name.rc"
  ( rc=0; timeout --signal=TERM --kill-after=20 "$l" "$@" > "$out/logs/$name.log" 2>&1 || rc=$?
    echo "$rc" > "$out/logs/$name.rc" ) &
  spawned+=("$name")
}
# drain: waits for every spawned command; non-zero if one failed (its log's tail is shown).
drain() {
  wait || true
  local rc=0 n
  for n in "${spawned[@]}"; do
    if [ "$(cat "$out/logs/$n.rc" 2>/dev/null || echo 1)" != 0 ]; then
      rc=1; log "$n failed (status $(cat "$out/logs/$n.rc" 2>/dev/null || echo '?')):"
      tail -n 5 "$out/logs/$n.log" >&2
    fi
  done
  spawned=()
  return $rc
}

# --- Configs ----------------------------------------------------------------------------
# At 256 x 192 and below OpenCV's detector thresholds (tuned for photographs) leave SIFT and
# SURF a handful of features a rendered frame: lowered, SIFT localized 6 of 9 day pairs of a
# 256 x 192 world instead of 2, SURF 4 instead of 1 (docs/results.md, "starved of features").
features_json=""
if [ "$w" -le 256 ]; then
  features_json=', "features": {"classical": {"sift": {"contrast_threshold": 0.01},
                                "surf": {"hessian_threshold": 0.0005}}}'
fi
write_configs() {
  cat > "$out/config-A.json" <<EOF
{
  "synth": {"width": $w, "height": $h, "runs": $a_runs, "frames": $a_frames, "seed": 11,
            "write_depth": false, "world": {"use_photos": $photos, "opencv_data_dir": "$opencv_dir",
                      "skimage_data_dir": "$skimage_dir"},
            "schedule": {"first_repeat_hour": $a_first, "repeat_interval_hours": $a_step}},
  "data": {"pairs": {"train_pairs": $train_pairs, "test_pairs": $test_pairs, "seed": 1,
                     "query_runs": [$(seq_csv 1 $((a_runs - 1)))], "test_runs": [$a_test]},
           "loader": {"workers": $loader_workers, "disparity_cache": "$out/cache-A"}},
  "train": {"batch_size": $batch, "learning_rate": $lr, "seed": 1, "epochs": 1000$train_extra}$features_json$models_json
}
EOF
  cat > "$out/config-B.json" <<EOF
{
  "synth": {"width": $w, "height": $h, "runs": $b_runs, "frames": $b_frames, "seed": 29,
            "write_depth": false,
            "world": {"use_photos": false, "building_density": 1.3, "tree_density": 0.6,
                      "vehicle_density": 1.4, "unlit_fraction": 0.45,
                      "lamp_spacing_min": 30.0, "lamp_spacing_max": 55.0},
            "lighting": {"lamp_colour": [0.82, 0.9, 1.0], "lamp_intensity": 0.014,
                         "night_ambient": 9e-6, "window_lit_fraction": 0.5,
                         "headlight_intensity": 0.03, "fog_distance": 600.0},
            "schedule": {"first_repeat_hour": $b_first, "repeat_interval_hours": $b_step,
                         "max_cloudiness": 0.35}},
  "data": {"pairs": {"train_pairs": 0, "test_pairs": $b_test_pairs, "seed": 2,
                     "query_runs": [$(seq_csv 1 $((b_runs - 1)))],
                     "test_runs": [$(seq_csv 1 $((b_runs - 1)))]}}$features_json$models_json
}
EOF
}

world() {  # world A|B
  local d="$out/world-$1"
  [ -f "$d/manifest.txt" ] && { log "world $1: present"; return 0; }
  log "world $1: rendering ($w x $h)"
  "$bin/noctua" --config "$out/config-$1.json" synth --out "$d" > "$out/logs/synth-$1.log" 2>&1
  "$bin/noctua" --config "$out/config-$1.json" data manifest --data "$d" \
    --out "$d/manifest.tmp" > "$out/logs/manifest-$1.log" 2>&1
  mv "$d/manifest.tmp" "$d/manifest.txt"
  tail -n 4 "$out/logs/manifest-$1.log"
}

# --- Training ---------------------------------------------------------------------------
# Every trained stage gets the same number of optimiser steps of the same batch size.
train() {  # train METHOD [--pretrained-featnet CKPT]
  local m="$1"; shift
  local d="$out/train/$m"
  wanted "$m" || return 0
  [ -f "$d/$m.ckpt" ] && { log "train $m: done"; return 0; }
  spawn "train-$m" "$bin/noctua" --config "$out/config-A.json" train --local --method "$m" \
    --data "$out/world-A" --manifest "$out/world-A/manifest.txt" --out "$d" --resume auto \
    --device "$device" --max-steps "$steps" --max-seconds "$train_seconds" \
    --checkpoint-every "$ckpt_every" --validate-every "$validate_every" \
    --validation-pairs "$val_pairs" --log-every 20 "$@"
}
featnet_ckpt="$out/train/featnet/featnet.ckpt"

# --- Evaluation ---------------------------------------------------------------------------
learned=(featnet transnet transnet-after-featnet joint transnet-surf sumlog sumlog-e mlp-e)
classical=(surf sift orb)
# The pretrained XFeat row, when its weights are there (tools/fetch_xfeat.sh).
xfeat_weights="${NOCTUA_WEIGHTS_DIR:-$HOME/.cache/noctua/weights}/xfeat.ntf"
if [ -f "$xfeat_weights" ]; then
  classical+=(xfeat)
else
  log "xfeat: no $xfeat_weights (tools/fetch_xfeat.sh): its row is not evaluated"
fi
if [ -f "$(dirname "$xfeat_weights")/xfeat_lighterglue.ntf" ]; then
  classical+=(xfeat-lighterglue)
else
  log "xfeat-lighterglue: no LighterGlue weights beside $xfeat_weights (tools/fetch_xfeat.sh)"
fi
# The pretrained DISK + LightGlue row, when both weight files are there (tools/fetch_lightglue.sh).
weights_dir="$(dirname "$xfeat_weights")"
if [ -f "$weights_dir/disk.ntf" ] && [ -f "$weights_dir/disk_lightglue.ntf" ]; then
  classical+=(disk-lightglue)
else
  log "disk-lightglue: no disk.ntf and disk_lightglue.ntf in $weights_dir (tools/fetch_lightglue.sh)"
fi
if [ -f "$weights_dir/aliked.ntf" ] && [ -f "$weights_dir/aliked_lightglue.ntf" ]; then
  classical+=(aliked-lightglue)
else
  log "aliked-lightglue: no aliked.ntf and aliked_lightglue.ntf in $weights_dir (tools/fetch_lightglue.sh)"
fi
pretrained=(xfeat xfeat-lighterglue disk-lightglue aliked-lightglue)
evaluate() {  # evaluate WORLD METHOD
  local wd="$1" m="$2" j="$out/eval/$1-$2.json" args=()
  wanted "$m" || return 0
  [ -f "$j" ] && return 0
  if [[ " ${learned[*]} " == *" $m "* ]]; then
    [ -f "$out/train/$m/$m.ckpt" ] || { log "eval $wd $m: no checkpoint, skipped"; return 0; }
    args=(--checkpoint "$m=$out/train/$m/$m.ckpt" --device "$device")
  elif [[ " ${pretrained[*]} " == *" $m "* ]]; then
    args=(--device "$device")  # networks too: on the device the learned rows use
  fi
  spawn "eval-$wd-$m" "$bin/noctua" --config "$out/config-A.json" eval --data "$out/world-$wd" \
    --manifest "$out/world-$wd/manifest.txt" --method "$m" "${args[@]}" --json "$j" \
    --max-pairs "$eval_pairs"
}

# --- Phases -------------------------------------------------------------------------------
write_configs
log "scale $scale: $w x $h, $steps steps x batch $batch per trained stage" \
  "$([ "$train_seconds" != 0 ] && echo "or $train_seconds s"), device $device"
log "training pairs $train_pairs; test pairs: world A $test_pairs, world B $b_test_pairs" \
  "(evaluated: $([ "$eval_pairs" -gt 0 ] && echo "the first $eval_pairs" || echo all))"
rc=0
if has data; then world A; world B; fi
if has train; then
  # Independent of a pretrained FeatNet first; then the rows that train in front of it.
  train featnet; train joint; train transnet-surf
  drain || rc=1
  if [ -f "$featnet_ckpt" ]; then
    for m in transnet transnet-after-featnet sumlog sumlog-e mlp-e; do
      train "$m" --pretrained-featnet "$featnet_ckpt"
    done
    drain || rc=1
  else
    log "featnet has not finished: the rows trained in front of it wait for the next run"
  fi
fi
if has eval; then
  for wd in A B; do for m in "${learned[@]}" "${classical[@]}"; do evaluate "$wd" "$m"; done; done
  drain || rc=1
fi
if has figures; then
  figure_methods=(joint transnet-after-featnet featnet)
  for m in "${figure_methods[@]}"; do
    ck="$out/train/$m/$m.ckpt"
    wanted "$m" || continue
    [ -f "$ck" ] || continue
    ls "$out/figures/figure4-$m-A-"* > /dev/null 2>&1 && continue
    log "figure 4: $m"
    for wd in A B; do
      spawn "figure-$m-$wd" "$bin/noctua" --config "$out/config-A.json" --log-level warn figure \
        --data "$out/world-$wd" --manifest "$out/world-$wd/manifest.txt" --method "$m" \
        --checkpoint "$ck" --pairs 3 --device "$device" --out "$out/figures/$m-$wd"
    done
  done
  drain || rc=1
  for m in "${figure_methods[@]}"; do for wd in A B; do
    for f in "$out/figures/$m-$wd/figure4-$m-"*.png; do
      [ -f "$f" ] && mv "$f" "$out/figures/$(basename "${f%.png}" | sed "s/figure4-$m-/figure4-$m-$wd-/").png"
    done
    rmdir "$out/figures/$m-$wd" 2> /dev/null || true
  done; done
fi
if has report; then
  log "report"
  /usr/bin/python3 "$root/tools/results/report.py" --results "$out" --scale "$scale" \
    --steps "$steps" --batch "$batch" --device "$device" || rc=1
fi
log "finished (rc $rc); results in $out"
exit $rc
