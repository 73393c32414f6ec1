#!/usr/bin/env bash
#SBATCH --job-name=noctua-train
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=4
#SBATCH --gpus-per-node=4
#SBATCH --cpus-per-task=8
#SBATCH --time=24:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --signal=B:USR1@300
#SBATCH --output=noctua-train-%j.out
#
# Noctua's cluster training job on Slurm (docs/deploy.md): noctua-coordinator on the first
# node of the allocation, one noctua-worker per GPU (one srun task each), everything durable
# on shared storage (the coordinator's journal and tokens, checkpoints, the job id, logs).
# A node failure or the time limit requeues the batch job (--requeue; USR1 five minutes
# before the limit calls `scontrol requeue`); the next run restarts the coordinator from its
# journal, finds the job it submitted, and the workers resume from the last committed
# checkpoint. A job that already succeeded is not trained again.
#
#   sbatch --export=ALL,NOCTUA_SHARED=/shared/noctua,NOCTUA_DATA=/shared/data \
#          deploy/slurm/noctua-train.sbatch
#
# Environment (defaults in brackets):
#   NOCTUA_SHARED    shared directory every node sees (required)
#   NOCTUA_BIN       directory of the four binaries [found on PATH]
#   NOCTUA_MODEL     registry name [joint]; NOCTUA_DATA dataset path; NOCTUA_SAMPLES [20000]
#   NOCTUA_CONFIG    JSON config file for the job; NOCTUA_SET "path=value ..." overrides
#   NOCTUA_SUBMIT_ARGS  more `noctua job submit` flags [--checkpoint-every 500]
#   NOCTUA_MIN_WORKERS  fewest workers a round starts with [all tasks]
#   NOCTUA_PORT      coordinator port [50051; 0 = any free port]
#   NOCTUA_BIND      coordinator listen address [0.0.0.0]
#   NOCTUA_TLS_DIR   mutual TLS, the production setting (docs/deploy.md): a directory holding
#                    deploy/k8s/make-certs.sh's ca.crt, coordinator.crt/.key, worker.crt/.key
#                    and client.crt/.key, readable on every node [unset: plaintext, with a
#                    warning; the role tokens are checked either way]
#   NOCTUA_DATA_ROOT directory a job's data must lie in [dirname of NOCTUA_DATA, else
#                    anywhere]; checkpoints must lie in NOCTUA_SHARED/checkpoints
#   NOCTUA_DEVICE, NOCTUA_WORKER_HOST, NOCTUA_WORKER_ARGS, NOCTUA_WORKER_RESTARTS:
#                    see worker-task.sh
set -euo pipefail

shared="${NOCTUA_SHARED:?set NOCTUA_SHARED to a directory every node mounts}"
# sbatch runs a copy of this script from Slurm's spool directory: find worker-task.sh from
# the submit directory unless NOCTUA_DEPLOY says where deploy/slurm is.
here="${NOCTUA_DEPLOY:-}"
if [ -z "$here" ]; then
  for d in "$(dirname "${BASH_SOURCE[0]}")" "${SLURM_SUBMIT_DIR:-.}/deploy/slurm" \
           "${SLURM_SUBMIT_DIR:-.}"; do
    if [ -x "$d/worker-task.sh" ]; then here="$(cd "$d" && pwd)"; break; fi
  done
fi
[ -n "$here" ] || { echo "noctua-train: worker-task.sh not found (set NOCTUA_DEPLOY)" >&2; exit 1; }
bin="${NOCTUA_BIN:-}"
if [ -z "$bin" ]; then bin="$(dirname "$(command -v noctua-coordinator)")"; fi
export NOCTUA_BIN="$bin"
job_key="${SLURM_JOB_ID:?not inside a Slurm allocation}"
ntasks="${SLURM_NTASKS:?}"
mkdir -p "$shared/state" "$shared/checkpoints" "$shared/logs/$job_key"
logs="$shared/logs/$job_key"
export MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736
say() { echo "[noctua-train $(date +%T)] $*"; }

# Mutual TLS: the coordinator serves only callers with a certificate of the cluster's CA;
# this script's `noctua job` calls present client.crt, the workers worker.crt
# (worker-task.sh). Certificates name the coordinator noctua-coordinator whatever the node.
coord_tls=(); client_tls=()
tls="${NOCTUA_TLS_DIR:-}"
if [ -n "$tls" ]; then
  for f in ca.crt coordinator.crt coordinator.key worker.crt worker.key client.crt client.key; do
    [ -r "$tls/$f" ] || {
      echo "noctua-train: $tls/$f missing or unreadable (deploy/k8s/make-certs.sh $tls)" >&2
      exit 1
    }
  done
  coord_tls=(--tls-cert "$tls/coordinator.crt" --tls-key "$tls/coordinator.key"
             --tls-client-ca "$tls/ca.crt")
  client_tls=(--tls-ca "$tls/ca.crt" --tls-client-cert "$tls/client.crt"
              --tls-client-key "$tls/client.key" --tls-server-name noctua-coordinator)
  export NOCTUA_TLS_DIR="$tls"
fi
# Confine what a job may name to the allocation's storage (docs/distributed.md, "Security").
roots=(--checkpoint-root "$shared/checkpoints")
data_root="${NOCTUA_DATA_ROOT:-}"
if [ -z "$data_root" ] && [ -n "${NOCTUA_DATA:-}" ]; then data_root="$(dirname "$NOCTUA_DATA")"; fi
[ -n "$data_root" ] && roots+=(--data-root "$data_root")

mapfile -t nodes < <(scontrol show hostnames "$SLURM_JOB_NODELIST")
head="${nodes[0]}"
say "job $job_key (restart ${SLURM_RESTART_COUNT:-0}): ${#nodes[@]} node(s), $ntasks worker task(s), coordinator on $head"
[ -n "$tls" ] || say "warning: no NOCTUA_TLS_DIR: the coordinator serves plaintext (tokens only)"

coord_pid=""; workers_pid=""; watch_pid=""
stop() {  # stop the steps: workers first (they finish their step and leave), then the coordinator
  local p
  for p in $watch_pid $workers_pid; do kill -TERM "$p" 2>/dev/null || true; done
  for p in $watch_pid $workers_pid; do wait "$p" 2>/dev/null || true; done
  if [ -n "$coord_pid" ]; then
    kill -TERM "$coord_pid" 2>/dev/null || true
    wait "$coord_pid" 2>/dev/null || true
  fi
  watch_pid=""; workers_pid=""; coord_pid=""
}
# shellcheck disable=SC2317  # invoked by the USR1 trap
requeue() {
  say "time limit near: requeueing; the next run resumes from the last checkpoint"
  scontrol requeue "$job_key"
  stop
  exit 0
}
trap requeue USR1
trap stop EXIT
trap 'exit 143' TERM INT

# ---- the coordinator, on the first node, state on shared storage --------------------------
rm -f "$shared/coordinator.port"
srun --nodes=1 --ntasks=1 --nodelist="$head" --overlap --cpus-per-task=1 --gres=none \
  --kill-on-bad-exit=0 \
  "$bin/noctua-coordinator" --listen "${NOCTUA_BIND:-0.0.0.0}:${NOCTUA_PORT:-50051}" \
    --port-file "$shared/coordinator.port" --state-dir "$shared/state" \
    "${coord_tls[@]}" "${roots[@]}" > "$logs/coordinator.log" 2>&1 &
coord_pid=$!
for _ in $(seq 1 600); do
  [ -s "$shared/coordinator.port" ] && [ -s "$shared/state/worker-token" ] && break
  kill -0 "$coord_pid" 2>/dev/null || { cat "$logs/coordinator.log" >&2; exit 1; }
  sleep 0.1
done
[ -s "$shared/coordinator.port" ] || { echo "noctua-train: coordinator did not start" >&2; exit 1; }
NOCTUA_COORDINATOR="$head:$(cat "$shared/coordinator.port")"
export NOCTUA_COORDINATOR
# Two credentials (docs/distributed.md, "Security"): the jobs token for this script's `noctua
# job` calls, the worker token for the workers (worker-task.sh).
export NOCTUA_TOKEN_FILE="$shared/state/token"
export NOCTUA_WORKER_TOKEN_FILE="$shared/state/worker-token"
J=("$bin/noctua" job --coordinator "$NOCTUA_COORDINATOR" --token-file "$NOCTUA_TOKEN_FILE"
   "${client_tls[@]}")
say "coordinator at $NOCTUA_COORDINATOR"

# ---- the job: submitted once, found again after a requeue ---------------------------------
state_of() {
  "${J[@]}" status "$1" --json | /usr/bin/python3 -c 'import json,sys; print(json.load(sys.stdin)["state"])'
}
if [ -s "$shared/job-id" ]; then
  job=$(cat "$shared/job-id")
  state=$(state_of "$job")
  say "resuming $job ($state)"
  case "$state" in
    *SUCCEEDED*) say "$job already succeeded"; exit 0 ;;
    *FAILED*|*CANCELLED*) echo "noctua-train: $job is $state; remove $shared/job-id to start again" >&2; exit 1 ;;
  esac
else
  cfg=()
  [ -n "${NOCTUA_CONFIG:-}" ] && cfg+=(--config "$NOCTUA_CONFIG")
  for s in ${NOCTUA_SET:-}; do cfg+=(--set "$s"); done
  data=()
  [ -n "${NOCTUA_DATA:-}" ] && data+=(--data "$NOCTUA_DATA")
  # shellcheck disable=SC2206  # NOCTUA_SUBMIT_ARGS is a list of flags
  extra=(${NOCTUA_SUBMIT_ARGS:---checkpoint-every 500})
  job=$("$bin/noctua" "${cfg[@]}" job --coordinator "$NOCTUA_COORDINATOR" \
          --token-file "$NOCTUA_TOKEN_FILE" "${client_tls[@]}" submit --name "slurm-$job_key" \
          --model "${NOCTUA_MODEL:-joint}" "${data[@]}" --samples "${NOCTUA_SAMPLES:-20000}" \
          --checkpoint-dir "$shared/checkpoints" --min-workers "${NOCTUA_MIN_WORKERS:-$ntasks}" \
          --max-workers "$ntasks" "${extra[@]}")
  echo "$job" > "$shared/job-id.tmp" && mv "$shared/job-id.tmp" "$shared/job-id"
  say "submitted $job"
fi
export NOCTUA_JOB="$job"

# ---- one worker per task (per GPU) --------------------------------------------------------
# --cpus-per-task again: srun 22.05+ does not take it over from sbatch.
srun --ntasks="$ntasks" --cpus-per-task="${SLURM_CPUS_PER_TASK:-1}" --kill-on-bad-exit=0 \
  "$here/worker-task.sh" &
workers_pid=$!

# Follow the job; in the background so that USR1 (requeue) is handled at once.
"${J[@]}" watch "$job" > "$logs/watch.log" 2>&1 &
watch_pid=$!
rc=0
wait "$watch_pid" || rc=$?
watch_pid=""
tail -n 3 "$logs/watch.log"
if [ "$rc" -eq 0 ]; then
  # Every rank leaves once it sees the final checkpoint: wait for them, then stop the rest.
  wait "$workers_pid" || say "worker step ended with $?"
  workers_pid=""
  say "$job succeeded: $("${J[@]}" status "$job" --json | /usr/bin/python3 -c \
    'import json,sys; print(json.load(sys.stdin)["last_checkpoint"]["path"])')"
else
  say "$job did not succeed (watch exit $rc)"
fi
stop
exit "$rc"
