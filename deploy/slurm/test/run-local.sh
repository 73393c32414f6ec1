#!/usr/bin/env bash
# Runs deploy/slurm/noctua-train.sbatch on this machine, on loopback, with the stand-in
# srun and scontrol of this directory (deploy/check.sh calls it). A one-node "allocation" of
# two tasks trains the toy-regression model with two CPU workers:
#   1. the first run is sent USR1 (Slurm's time-limit warning) once a checkpoint is committed:
#      it must call `scontrol requeue`, stop every process it started and exit 0;
#   2. the requeued run (same shared directory) must restart the coordinator from its journal,
#      resume the same job from the checkpoint and finish it: SUCCEEDED, every step trained;
#   3. a third run must see the job succeeded and submit nothing.
# Every run serves mutual TLS (NOCTUA_TLS_DIR, certificates from deploy/k8s/make-certs.sh).
# First, a run of its own (another job id and shared directory) whose job waits for workers
# that never come (they exit at a bad flag): its coordinator must refuse a caller without a
# client certificate, a plaintext one, and a job whose checkpoint directory lies outside the
# allocation's storage.
# After each run no process the stand-in srun started may be left.
#   run-local.sh <bin dir>
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bin="$(cd "${1:?usage: run-local.sh <bin dir>}" && pwd)"
tmp="$(mktemp -d /tmp/noctua-slurm-test.XXXXXX)"
script_pid=""
ours() {  # ours <pid>: alive and started under this test (a pid may have been reused since)
  [ -r "/proc/$1/environ" ] && tr '\0' '\n' < "/proc/$1/environ" 2>/dev/null \
    | grep -qx "FAKE_SLURM_DIR=$tmp/slurm"
}
cleanup() {
  if [ -n "$script_pid" ]; then kill -TERM "$script_pid" 2>/dev/null || true; fi
  if [ -f "$tmp/slurm/pids" ]; then
    while read -r pid _; do if ours "$pid"; then kill -KILL "$pid" 2>/dev/null || true; fi
    done < "$tmp/slurm/pids"
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT
say() { echo "[slurm-test $(date +%T)] $*"; }
fail() {
  echo "slurm-test: $*" >&2
  tail -n 30 "$tmp"/run*.log "$tmp"/shared*/logs/*/*.log >&2 || true
  exit 1
}

samples=2048 batch=16 epochs=3
steps=$(( epochs * ((samples + batch - 1) / batch) ))
mkdir -p "$tmp/slurm" "$tmp/shared"
"$here/../../k8s/make-certs.sh" "$tmp/tls" > /dev/null
export PATH="$here:$PATH" FAKE_SLURM_DIR="$tmp/slurm"
export SLURM_JOB_ID=4242 SLURM_JOB_NODELIST=localhost SLURM_NNODES=1 SLURM_NTASKS=2 \
       SLURM_NTASKS_PER_NODE=2 SLURM_CPUS_PER_TASK=1 SLURM_SUBMIT_DIR="$tmp"
export NOCTUA_SHARED="$tmp/shared" NOCTUA_BIN="$bin" NOCTUA_DEPLOY="$here/.." \
       NOCTUA_MODEL=toy-regression NOCTUA_SAMPLES=$samples NOCTUA_PORT=0 \
       NOCTUA_BIND=127.0.0.1 NOCTUA_WORKER_HOST=127.0.0.1 NOCTUA_DEVICE=cpu \
       NOCTUA_SET="train.epochs=$epochs train.batch_size=$batch train.seed=3" \
       NOCTUA_SUBMIT_ARGS="--checkpoint-every 20 --rendezvous-grace 0.5" \
       NOCTUA_TLS_DIR="$tmp/tls"

no_leftovers() {
  local live=0
  while read -r pid rest; do
    if ours "$pid"; then echo "left running: $pid $rest" >&2; live=1; fi
  done < "$tmp/slurm/pids"
  [ "$live" = 0 ] || fail "processes left after $1"
}

# ---- 0: who may call, and where a job may write --------------------------------------------
say "run 0: mutual TLS and confined paths"
mkdir -p "$tmp/shared0"
SLURM_JOB_ID=4241 NOCTUA_SHARED="$tmp/shared0" NOCTUA_WORKER_ARGS=--not-a-flag \
  NOCTUA_WORKER_RESTARTS=0 \
  bash "$here/../noctua-train.sbatch" > "$tmp/run0.log" 2>&1 &
script_pid=$!
for _ in $(seq 1 300); do
  grep -q "submitted" "$tmp/run0.log" && break
  kill -0 "$script_pid" 2>/dev/null || fail "run 0 ended before submitting"
  sleep 0.1
done
grep -q "submitted" "$tmp/run0.log" || fail "run 0 submitted no job in 30 s"
C=("$bin/noctua" job --coordinator "localhost:$(cat "$tmp/shared0/coordinator.port")"
   --token-file "$tmp/shared0/state/token" --timeout 5)
T=(--tls-ca "$tmp/tls/ca.crt" --tls-server-name noctua-coordinator)
M=(--tls-client-cert "$tmp/tls/client.crt" --tls-client-key "$tmp/tls/client.key")
"${C[@]}" "${T[@]}" "${M[@]}" list > /dev/null 2> "$tmp/err" ||
  fail "run 0: the operator's client certificate was refused: $(cat "$tmp/err")"
if "${C[@]}" "${T[@]}" "${M[@]}" submit --name escape --model toy-regression --samples 64 \
     --checkpoint-dir / > /dev/null 2> "$tmp/err"; then
  fail "run 0: a job checkpointing to / was accepted"
fi
grep -q "checkpoint" "$tmp/err" ||
  fail "run 0: the refusal does not name the checkpoint: $(cat "$tmp/err")"
if "${C[@]}" list > /dev/null 2>&1; then fail "run 0: the coordinator answered plaintext"; fi
if "${C[@]}" "${T[@]}" list > /dev/null 2>&1; then
  fail "run 0: the coordinator answered a caller without a client certificate"
fi
kill -TERM "$script_pid"
wait "$script_pid" || true
script_pid=""
no_leftovers "run 0"
say "run 0: only callers with a certificate of the CA are served; / is refused for checkpoints"

# ---- 1: time-limit warning -> requeue ----------------------------------------------------
say "run 1: train, USR1 after the first checkpoint"
bash "$here/../noctua-train.sbatch" > "$tmp/run1.log" 2>&1 &
script_pid=$!
for _ in $(seq 1 600); do
  compgen -G "$tmp/shared/checkpoints/*/step-*.nck" > /dev/null && break
  kill -0 "$script_pid" 2>/dev/null || fail "run 1 ended before a checkpoint"
  sleep 0.1
done
compgen -G "$tmp/shared/checkpoints/*/step-*.nck" > /dev/null || fail "no checkpoint in 60 s"
kill -USR1 "$script_pid"
rc=0; wait "$script_pid" || rc=$?
script_pid=""
[ "$rc" -eq 0 ] || fail "run 1 exited $rc after USR1"
grep -qx 4242 "$tmp/slurm/requeue.log" || fail "run 1 did not call scontrol requeue 4242"
no_leftovers "run 1"
job=$(cat "$tmp/shared/job-id")
say "run 1: requeued $job, nothing left running"

# ---- 2: the requeued run resumes and finishes --------------------------------------------
say "run 2: requeued run"
SLURM_RESTART_COUNT=1 bash "$here/../noctua-train.sbatch" > "$tmp/run2.log" 2>&1 \
  || fail "run 2 exited $?"
grep -q "resuming $job" "$tmp/run2.log" || fail "run 2 did not resume $job"
grep -q "$job succeeded" "$tmp/run2.log" || fail "run 2: $job did not succeed"
# Both ranks of the requeued run started from the committed checkpoint, not from scratch.
for r in 0 1; do
  grep -qE "round [0-9]+: rank [01] of 2, from step [1-9]" "$tmp/shared/logs/4242/worker-$r.log" \
    || fail "run 2: worker $r did not resume from a checkpoint"
done
no_leftovers "run 2"

# ---- 3: nothing to do --------------------------------------------------------------------
SLURM_RESTART_COUNT=2 bash "$here/../noctua-train.sbatch" > "$tmp/run3.log" 2>&1 \
  || fail "run 3 exited $?"
grep -q "$job already succeeded" "$tmp/run3.log" || fail "run 3 did not see the job done"
no_leftovers "run 3"

# ---- what the coordinator's journal says -------------------------------------------------
"$bin/noctua-coordinator" --listen 127.0.0.1:0 --port-file "$tmp/port" \
  --state-dir "$tmp/shared/state" > "$tmp/coordinator-after.log" 2>&1 &
cpid=$!
echo "$cpid after" >> "$tmp/slurm/pids"
for _ in $(seq 1 100); do [ -s "$tmp/port" ] && break; sleep 0.1; done
J=("$bin/noctua" job --coordinator "127.0.0.1:$(cat "$tmp/port")" --token-file "$tmp/shared/state/token")
"${J[@]}" status "$job" --json > "$tmp/status.json"
"${J[@]}" list --all > "$tmp/list.txt"
kill -TERM "$cpid"; wait "$cpid"
/usr/bin/python3 - "$tmp/status.json" "$tmp/list.txt" "$steps" <<'PY'
import json, sys
st = json.load(open(sys.argv[1]))
jobs = [l for l in open(sys.argv[2]).read().splitlines()[1:] if l.strip()]
steps = int(sys.argv[3])
assert "SUCCEEDED" in st["state"], st["state"]
ck = st["last_checkpoint"]
assert int(ck["global_step"]) == steps, (ck, steps)
assert len(jobs) == 1, jobs  # the requeued runs submitted nothing
print(f"slurm-test: {st['job_id']} SUCCEEDED at step {ck['global_step']} of {steps}, one job submitted")
PY
workers=$(grep -l "rank" "$tmp"/shared/logs/4242/worker-*.log | wc -l)
[ "$workers" -eq 2 ] || fail "expected logs of 2 workers, found $workers"
say "ok: requeue, resume and completion under the stand-in srun"
