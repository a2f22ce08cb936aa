#!/bin/bash
# Starts one rayfarm worker on every node of a Slurm allocation, against a master that
# already runs (on an office machine or a login node). The workers drain and leave
# when the job ends or is cancelled: Slurm's SIGTERM makes each hand back its queued
# buckets and finish the ones on its threads.
#
#   sbatch --nodes=8 deploy/slurm/rayfarm-workers.sbatch
#
# Settings, from the environment sbatch passes on:
#   RAYFARM_MASTER    HOST:PORT of the master (required)
#   RAYFARM_KEY_FILE  the worker key on a file system the nodes share
#                     (default ~/.config/rayfarm/worker.key)
#   RAYFARM_WORKER    the rayfarm-worker binary (default: the one on PATH)
#SBATCH --job-name=rayfarm-workers
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --time=08:00:00
#SBATCH --signal=TERM@120
#SBATCH --output=rayfarm-workers-%j.log
set -euo pipefail

: "${RAYFARM_MASTER:?set RAYFARM_MASTER=HOST:PORT of a running master}"
export RAYFARM_MASTER
export RAYFARM_KEY_FILE="${RAYFARM_KEY_FILE:-$HOME/.config/rayfarm/worker.key}"
worker="${RAYFARM_WORKER:-$(command -v rayfarm-worker || true)}"
if [ -z "$worker" ] || [ ! -x "$worker" ]; then
    echo "rayfarm-workers: no rayfarm-worker binary (set RAYFARM_WORKER)" >&2
    exit 1
fi
if [ ! -r "$RAYFARM_KEY_FILE" ]; then
    echo "rayfarm-workers: cannot read the worker key $RAYFARM_KEY_FILE" >&2
    exit 1
fi

echo "rayfarm-workers: ${SLURM_JOB_NUM_NODES:-?} nodes (${SLURM_JOB_NODELIST:-?}) against $RAYFARM_MASTER"
# One task per node, given all the node's CPUs (--exclusive; the batch node's count:
# a partition of like nodes), so a cgroup-confined task still has every core; each
# worker runs a thread per CPU it may use (nproc honours the confinement), keeps its
# asset cache in node-local scratch, and is named after the node and the job.
# shellcheck disable=SC2016  # expanded by the task's shell on each node
srun --ntasks-per-node=1 --cpus-per-task="${SLURM_CPUS_ON_NODE:-1}" --kill-on-bad-exit=0 bash -c '
    exec "$0" \
        --threads "$(nproc)" \
        --name "$(hostname -s)-slurm${SLURM_JOB_ID}" \
        --cache-dir "${TMPDIR:-/tmp}/rayfarm-cache-${SLURM_JOB_ID}"
' "$worker" &
srun_pid=$!
# Pass Slurm's warning signal on to the workers (srun forwards it to its tasks).
trap 'kill -TERM "$srun_pid" 2>/dev/null || true' TERM INT
wait "$srun_pid" || true
wait "$srun_pid" 2>/dev/null || true
echo "rayfarm-workers: done"
