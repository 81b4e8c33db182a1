#!/bin/bash
# One NacreLab worker per Slurm allocation, in remote mode: it needs the broker (Redis), the API URL
# and a worker token, and no file system shared with the API (docs/operations.md, "Workers on other
# machines"). Submit it once per worker wanted:
#
#     sbatch deploy/slurm/nacrelab-worker.sbatch                # 16 cores, 24 h
#     sbatch --cpus-per-task=32 --time=7-00:00:00 deploy/slurm/nacrelab-worker.sbatch
#
# `nacrelab` (or NACRELAB_COMMAND) must come from an install with the server extra: in a checkout,
#     pip install --require-hashes -r requirements.lock && pip install --no-deps --no-build-isolation .
# (docs/operations.md, "Starting a remote worker"); the base install alone refuses `worker` (exit 2).
#
# Secrets come from an env file readable by you only (chmod 600), never from the command line or
# this script: NACRELAB_WORKER_ENV names it, default ~/.config/nacrelab/worker.env; see
# worker.env.example beside this file.
#
# Stopping: Slurm sends SIGTERM to this batch shell 120 s before the time limit (--signal=B:TERM@120)
# and on `scancel`; the shell passes it to the worker, whose running job saves a checkpoint at its
# next chunk boundary (about 1 s), uploads it and goes back to the queue: another worker (this one's
# next allocation, or any other) resumes it from there. 120 s covers the soft-shutdown wait
# (NACRELAB_SOFT_SHUTDOWN_S, 10 s by default), the shutdown grace (NACRELAB_SHUTDOWN_GRACE_S, 30 s)
# and the upload of a large checkpoint.
#
#SBATCH --job-name=nacrelab-worker
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=16
#SBATCH --time=24:00:00
#SBATCH --signal=B:TERM@120
#SBATCH --output=nacrelab-worker-%j.out

set -euo pipefail

env_file=${NACRELAB_WORKER_ENV:-$HOME/.config/nacrelab/worker.env}
if [[ ! -r $env_file ]]; then
    echo "nacrelab-worker: env file $env_file not found (set NACRELAB_WORKER_ENV or create it from worker.env.example)" >&2
    exit 2
fi
mode=$(stat -c %a "$env_file")
if (( (8#$mode & 8#077) != 0 )); then
    echo "nacrelab-worker: $env_file is mode $mode: others can read the worker token; run chmod 600 $env_file" >&2
    exit 2
fi
set -a
# shellcheck disable=SC1090
. "$env_file"
set +a
for var in REDIS_URL NACRELAB_API_URL NACRELAB_WORKER_TOKEN; do
    if [[ -z ${!var:-} ]]; then
        echo "nacrelab-worker: $var is not set in $env_file" >&2
        exit 2
    fi
done

# One job at a time, parallel inside Numba over every core of the allocation (and nothing else
# multithreaded beside it: cmd_worker sets the BLAS/OpenMP counts to the same number).
export NUMBA_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
# The worker's own files: engine caches and the running job's checkpoint and result before upload.
# Node-local scratch by default; NACRELAB_SCRATCH (e.g. a per-user folder on a parallel file system)
# keeps the compile cache from one allocation to the next.
scratch=${NACRELAB_SCRATCH:-${TMPDIR:-/tmp}/nacrelab-worker-${SLURM_JOB_ID:-$$}}
mkdir -p "$scratch"
chmod 700 "$scratch"
export NACRELAB_DATA_DIR=$scratch

# In the background, so that this shell is free to take SIGTERM and pass it on (a foreground child
# would keep bash from running the trap until it exits).
${NACRELAB_COMMAND:-nacrelab} worker --remote --threads "$NUMBA_NUM_THREADS" \
    --name "nacrelab-slurm-${SLURM_JOB_ID:-$$}@%h" &
worker=$!
trap 'echo "nacrelab-worker: SIGTERM: stopping the worker (its job goes back to the queue)" >&2; kill -TERM "$worker" 2>/dev/null || true' TERM
status=0
while kill -0 "$worker" 2>/dev/null; do
    wait "$worker" && status=0 || status=$?   # returns early when the trap ran; loop until the worker exits
done
exit "$status"
