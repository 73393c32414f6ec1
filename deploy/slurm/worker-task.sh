#!/usr/bin/env bash
# One noctua-worker rank, as an srun task of noctua-train.sbatch. Picks this task's GPU, the
# address its collective binds (peers on other nodes connect to it), a stable name and a
# scratch directory, and restarts the worker if it exits with an error (a crashed rank
# rejoins; the coordinator starts a new round from the last checkpoint). Exits 0 when the
# training job is done. SIGTERM is passed on: the worker finishes its step and leaves.
# Environment: NOCTUA_BIN, NOCTUA_COORDINATOR, NOCTUA_WORKER_TOKEN_FILE, NOCTUA_JOB (set by
# noctua-train.sbatch); optional:
#   NOCTUA_DEVICE        [cuda:N: the one visible GPU, else the task's local id]
#   NOCTUA_WORKER_HOST   [this node's hostname: it must resolve to an address peers reach]
#   NOCTUA_WORKER_THREADS [SLURM_CPUS_PER_TASK]
#   NOCTUA_WORKER_ARGS   more noctua-worker flags (e.g. --bucket-mb 50)
#   NOCTUA_WORKER_RESTARTS [3]; NOCTUA_LOG_DIR [$NOCTUA_SHARED/logs/$SLURM_JOB_ID]
#   NOCTUA_TLS_DIR       mutual TLS to the coordinator with its ca.crt and worker.crt/.key
set -euo pipefail
rank="${SLURM_PROCID:?not an srun task}"
local_id="${SLURM_LOCALID:-0}"
if [ -n "${NOCTUA_DEVICE:-}" ]; then
  device="$NOCTUA_DEVICE"
elif [ -n "${CUDA_VISIBLE_DEVICES:-}" ] && [[ "$CUDA_VISIBLE_DEVICES" != *,* ]]; then
  device="cuda:0"           # Slurm bound one GPU to this task
else
  device="cuda:$local_id"   # all the node's GPUs are visible: take the task's own
fi
host="${NOCTUA_WORKER_HOST:-$(hostname)}"
logs="${NOCTUA_LOG_DIR:-${NOCTUA_SHARED:-/tmp}/logs/${SLURM_JOB_ID:-local}}"
workdir="${TMPDIR:-/tmp}/noctua-worker-${SLURM_JOB_ID:-local}-$rank"
mkdir -p "$logs" "$workdir"
# shellcheck disable=SC2206  # a list of flags
extra=(${NOCTUA_WORKER_ARGS:-})
if [ -n "${NOCTUA_TLS_DIR:-}" ]; then
  extra+=(--tls-ca "$NOCTUA_TLS_DIR/ca.crt" --tls-client-cert "$NOCTUA_TLS_DIR/worker.crt"
          --tls-client-key "$NOCTUA_TLS_DIR/worker.key" --tls-server-name noctua-coordinator)
fi
child=""
trap '[ -n "$child" ] && kill -TERM "$child" 2>/dev/null; stopping=1' TERM INT
stopping=0
for attempt in $(seq 0 "${NOCTUA_WORKER_RESTARTS:-3}"); do
  "$NOCTUA_BIN/noctua-worker" --coordinator "$NOCTUA_COORDINATOR" \
    --token-file "$NOCTUA_WORKER_TOKEN_FILE" --job "$NOCTUA_JOB" \
    --name "slurm-${SLURM_JOB_ID:-local}-$rank" --host "$host" --device "$device" \
    --threads "${NOCTUA_WORKER_THREADS:-${SLURM_CPUS_PER_TASK:-0}}" --workdir "$workdir" \
    "${extra[@]}" >> "$logs/worker-$rank.log" 2>&1 &
  child=$!
  rc=0
  wait "$child" || rc=$?
  # A signal interrupts wait; wait again for the worker to leave its round.
  while kill -0 "$child" 2>/dev/null; do wait "$child" || rc=$?; done
  child=""
  if [ "$rc" -eq 0 ] || [ "$stopping" = 1 ]; then exit "$rc"; fi
  echo "worker-task: rank $rank exited $rc (attempt $attempt); restarting" >> "$logs/worker-$rank.log"
  sleep 5
done
exit "$rc"
