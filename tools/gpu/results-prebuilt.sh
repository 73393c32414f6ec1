#!/usr/bin/env bash
# The GPU scale of docs/results.md from the prebuilt binaries (tools/gpu/prebuild.sh), one
# device call after another on one warm machine; nothing is built there.
#
#   tools/gpu/results-prebuilt.sh OUT_DIR [DEADLINE_S] [TRAIN_S] [EXTEND]
#
# Each call does what is not done yet and stops DEADLINE_S seconds (default 560) after it
# started, packing what exists into OUT_DIR:
#   1. unpacks .gpu/prebuilt.tar.xz, the photographs of .gpu/extra.tgz and the ImageNet
#      VGG16 of .gpu/vgg16_half.npz (tools/gpu/vgg16_half.py pack; once per machine; carry
#      all three: without the last the networks start from seeded random weights), and uses
#      the pretrained rows' weights carried in .gpu/ (xfeat.ntf, xfeat_lighterglue.ntf,
#      disk.ntf, aliked.ntf and their LightGlues, each also as X.half.npz: prebuilt_weights in
#      prebuilt-env.sh) for those rows, evaluated on the device beside the classical rows;
#   2. renders the two worlds of tools/results/run.sh --scale gpu on the CPU cores;
#   3. trains featnet, joint and transnet-surf (NOCTUA_RESULTS_FIRST) side by side on the GPU,
#      TRAIN_S seconds each
#      (default: what the deadline leaves after the evaluations), while SURF, SIFT and ORB are
#      evaluated on the CPU cores (and XFeat on the GPU); then evaluates the three on both
#      worlds, where the deadline leaves room;
#   3b. with EXTEND = a comma list of those rows (e.g. featnet,joint), the next call continues
#      their training from their checkpoints (Adam's state included) for TRAIN_S more seconds,
#      side by side, once: a longer run than one call can hold. What step 3 evaluated moves to
#      eval-first/, its final checkpoints to train/METHOD/METHOD-first.ckpt; then they are
#      evaluated (the rest of step 3's rows wait for step 4's evaluations);
#   4. (a later call) trains the rows that sit in front of the trained FeatNet, side by side,
#      and evaluates them; then Figure 4.
# OUT_DIR receives results.tgz (configs, logs, training logs with validation curves,
# evaluations, figures; no checkpoints or images) and progress.txt. The report is made here
# afterwards: tools/results/report.py --results DIR (matplotlib is not on the GPU machine).
# On a machine without a GPU, NOCTUA_RESULTS_DEVICE=cpu NOCTUA_RESULTS_SCALE=smoke runs the
# same sequence as a dry run.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="$1"; deadline="${2:-560}"; train_s="${3:-}"; extend="${4:-}"
t0=$(date +%s)
pre="${NOCTUA_PREBUILT_DIR:-/root/p}" res="${NOCTUA_RESULTS_DIR:-/root/results-gpu}"
device="${NOCTUA_RESULTS_DEVICE:-cuda:0}" scale="${NOCTUA_RESULTS_SCALE:-gpu}"
mkdir -p "$out" "$res/logs"
. "$root/tools/gpu/prebuilt-env.sh"
elapsed() { echo $(( $(date +%s) - t0 )); }
left() { echo $(( deadline - $(elapsed) - 25 )); }
# run.sh and noctua train read 0 or less as "no limit": a phase the deadline has no room for
# is skipped instead of being started without one.
room() {  # room SECONDS WHAT
  [ "$1" -ge 30 ] && return 0
  log "skipped: $2 (only $1 s left before the deadline)"; return 1
}
log() { echo "== $(date +%T) [$(elapsed) s] $*"; }
rows() { echo $(( $(tr -cd , <<< "$1" | wc -c) + 1 )); }  # rows LIST: how many in a comma list
# budget REQUESTED RESERVE: the training seconds to ask for: what the deadline leaves after
# RESERVE seconds (for the evaluations) and 40 more (a training's start-up, about 10 s, its
# last step and its checkpoint), or REQUESTED where that is less. A request was once capped
# only 40 s short of the deadline: on a card whose start and rendering took longer than
# planned (an H100, 2026-12-25: 153 s) the two rows trained 340 s each and their evaluation
# found -1 s left and was skipped, losing the call's results. Before that, run.sh's
# deadline killed all three rows of a first call before their final checkpoints
# (2026-12-21).
budget() {
  local cap=$(( $(left) - $2 - 40 ))
  if [ -z "$1" ] || [ "$1" -gt "$cap" ]; then echo "$cap"; else echo "$1"; fi
}

{
  prebuilt_unpack || exit 1
  prebuilt_photos
  if [ "$device" != cpu ]; then
    log "card: $(nvidia-smi --query-gpu=name,memory.total --format=csv,noheader)"
  fi
  prebuilt_library_path || exit 1
  vgg="$(prebuilt_vgg "$res")"
  if [ -n "$vgg" ]; then export NOCTUA_VGG16_WEIGHTS="$vgg"; log "VGG16: ImageNet ($vgg)"; fi
  # The pretrained rows (run.sh evaluates each with the classical rows when its weights are
  # there). The carry limit rarely holds them beside the archive and VGG16: a later call may
  # carry them instead, since the worlds, checkpoints and evaluations stay on the machine.
  if prebuilt_weights "$pre/weights"; then export NOCTUA_WEIGHTS_DIR="$pre/weights"; fi
  export NCCL_NVLS_ENABLE=0 TORCH_SYMM_MEM_DISABLE_MULTICAST=1 NVSHMEM_DISABLE_NVLS=1
  R=(env NOCTUA_BIN="$pre/bin" bash "$root/tools/results/run.sh" --scale "$scale" --out "$res"
     --device "$device")
  room "$(left)" "rendering" && "${R[@]}" --phases data --deadline-s "$(left)" | tail -n 6
  # The classical rows need only the CPU: one thread each, beside the trainings' loaders.
  classical=""
  if room "$(left)" "the classical rows"; then
    OMP_NUM_THREADS=1 "${R[@]}" --phases eval --jobs 4 \
      --only surf,sift,orb,xfeat,xfeat-lighterglue,disk-lightglue,aliked-lightglue \
      --deadline-s "$(left)" > "$res/logs/classical.out" 2>&1 & classical=$!
  fi

  # NOCTUA_RESULTS_FIRST narrows step 3 (e.g. featnet,joint: a row left out is not trained,
  # and step 4 skips its evaluation); NOCTUA_RESULTS_REST narrows step 4 to some of its rows
  # where the lease is short. The first call records its rows in $res/first-rows and every
  # later call keeps them: a later call without the variable once took the default rows for
  # "not trained yet" and spent its lease on them instead of step 4 (2026-12-24).
  first="${NOCTUA_RESULTS_FIRST:-featnet,joint,transnet-surf}"
  if [ -f "$res/first-rows" ]; then
    recorded="$(cat "$res/first-rows")"
    if [ -n "${NOCTUA_RESULTS_FIRST:-}" ] && [ "$NOCTUA_RESULTS_FIRST" != "$recorded" ]; then
      log "NOCTUA_RESULTS_FIRST=$NOCTUA_RESULTS_FIRST ignored: the first call trained $recorded"
    fi
    first="$recorded"
  fi
  case ",$first," in
    *,featnet,*) ;;
    *) log "NOCTUA_RESULTS_FIRST=$first lacks featnet, which every later row needs"; exit 1 ;;
  esac
  echo "$first" > "$res/first-rows"
  first_done=true
  for m in ${first//,/ }; do [ -f "$res/train/$m/$m.ckpt" ] || first_done=false; done
  rest="${NOCTUA_RESULTS_REST:-transnet,transnet-after-featnet,sumlog,sumlog-e,mlp-e}"
  if [ "$first_done" = false ]; then
    # What the deadline leaves after 25 s of start-up and about 90 s of evaluation.
    t="$(budget "$train_s" 90)"
    room "$t" "training $first" && log "training $first for $t s each" &&
    "${R[@]}" --phases train --only "$first" --jobs "$(rows "$first")" --train-seconds "$t" \
      --deadline-s "$(left)" | grep -v '^== .*: done$' | tail -n 8
    room "$(( $(left) - 60 ))" "evaluating $first" &&
    "${R[@]}" --phases eval --only "$first" --jobs 6 --deadline-s "$(left)" | tail -n 4
  elif [ -n "$extend" ] && [ ! -f "$res/train/.extended" ]; then
    # Step 3b: the first checkpoints and evaluations step aside, so that run.sh resumes the
    # rows from checkpoint-latest.ckpt (the loop's state at the end of step 3) and evaluates
    # them again.
    mkdir -p "$res/eval-first"
    for m in ${extend//,/ }; do
      mv -f "$res/train/$m/$m.ckpt" "$res/train/$m/$m-first.ckpt" 2>/dev/null
      for w in A B; do mv -f "$res/eval/$w-$m.json" "$res/eval-first/" 2>/dev/null; done
    done
    touch "$res/train/.extended"
    n="$(rows "$extend")"
    t="$(budget "$train_s" 170)"
    room "$t" "continuing $extend" && log "continuing $extend for $t s more each" &&
    "${R[@]}" --phases train --only "$extend" --jobs "$n" --train-seconds "$t" \
      --deadline-s "$(left)" | grep -v '^== .*: done$' | tail -n 8
    room "$(left)" "evaluating $extend" &&
    "${R[@]}" --phases eval --only "$extend" --jobs 6 --deadline-s "$(left)" | tail -n 4
  elif [ -f "$res/train/featnet/featnet.ckpt" ]; then
    t="$(budget "$train_s" 120)"
    room "$t" "training $rest" &&
    log "training $rest for $t s each (in front of the trained FeatNet)" &&
    "${R[@]}" --phases train --only "$rest" --jobs 5 --train-seconds "$t" \
      --deadline-s "$(left)" | tail -n 8
    # The learned rows only: the classical and pretrained ones are the background job's.
    room "$(left)" "evaluating the learned rows" &&
    "${R[@]}" --phases eval --only "$first,$rest" --jobs 8 --deadline-s "$(left)" | tail -n 4
    room "$(left)" "figures" && "${R[@]}" --phases figures --deadline-s "$(left)" | tail -n 3
  fi
  if [ -n "$classical" ]; then wait "$classical"; tail -n 3 "$res/logs/classical.out"; fi
  log "packing"
  for m in "$res"/train/*/; do
    [ -d "$m" ] || continue
    n=$(basename "$m"); tail -n 1 "$res/logs/train-$n.log" 2>/dev/null | sed "s/^/$n: /"
  done
  [ "$device" != cpu ] && nvidia-smi --query-gpu=memory.used,utilization.gpu --format=csv,noheader
} > "$out/progress.txt" 2>&1
tar -C "$res" -czf "$out/results.tgz" --exclude='*.ckpt' --exclude='*.ntf' --exclude='world-*/run_*' \
  --exclude='cache-*' . 2>/dev/null
ls -la "$out" >> "$out/progress.txt"
tail -n 60 "$out/progress.txt"
