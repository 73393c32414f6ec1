#!/usr/bin/env bash
# CI smoke run of the README's main job (tools/main-job.sh) at its smallest: a world of 8 runs
# x 40 keyframes, 16 training pairs, two optimiser steps on a coordinator + 2 workers, 8 test
# pairs through the localizer's RPC; then the pretrained XFeat row over the RPC at night.
# Checks what must hold whatever the (untrained) numbers: the job succeeded, the checkpoint it
# committed was served, and every test pair was evaluated through the RPC by that model.
#   main_job_smoke.sh <repo root> <bin dir>
set -euo pipefail
root="$1"; bin="$2"
dir="$(mktemp -d /tmp/noctua-main-smoke.XXXXXX)"
trap 'rm -rf "$dir"' EXIT
NOCTUA_BIN="$bin" NOCTUA_MAIN_DIR="$dir/run" NOCTUA_MAIN_PAIRS=16 NOCTUA_MAIN_TEST_PAIRS=8 \
  NOCTUA_MAIN_BATCH=8 NOCTUA_MAIN_FRAMES=40 "$root/tools/main-job.sh" > "$dir/out.log" 2>&1 || {
  cat "$dir/out.log"; tail -n 20 "$dir"/run/*.log; exit 1; }
cat "$dir/out.log"
grep -q "SUCCEEDED" "$dir/out.log"
/usr/bin/python3 - "$dir/run" <<'PY'
import glob, hashlib, json, os, sys
run = sys.argv[1]
joint = json.load(open(os.path.join(run, "eval-joint.json")))
sift = json.load(open(os.path.join(run, "eval-sift.json")))
assert len(joint) == 1 and joint[0]["method"] == "joint", joint
assert joint[0]["overall"]["pairs"] == 8, joint[0]["overall"]
assert sift[0]["overall"]["pairs"] == 8, sift[0]["overall"]
# The model that answered is the committed checkpoint's (its content hash is in the version).
ck = sorted(glob.glob(os.path.join(run, "checkpoints", "*", "step-*.nck")))
assert ck, "no committed checkpoint"
want = "joint@" + hashlib.sha256(open(ck[-1], "rb").read()).hexdigest()[:12]
assert joint[0]["model_version"] == want, (joint[0]["model_version"], want)
print("main job smoke: ok,", joint[0]["model_version"], "over", joint[0]["overall"]["pairs"], "pairs")
# Step 4: the pretrained XFeat row served over LocalizePair localizes the night route's pairs
# (measured 2026-12-21: 10 of 16 within 0.25 m and 2 deg).
xfeat = json.load(open(os.path.join(run, "eval-xfeat.json")))
assert xfeat[0]["model_version"].startswith("xfeat@"), xfeat[0]["model_version"]
assert xfeat[0]["overall"]["pairs"] == 16, xfeat[0]["overall"]
assert xfeat[0]["overall"]["success_rate"] >= 0.4, xfeat[0]["overall"]
print("main job smoke: xfeat at night", xfeat[0]["overall"]["success_rate"], "success")
PY
