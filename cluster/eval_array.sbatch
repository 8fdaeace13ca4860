#!/bin/bash
# One shard of a sharded `pixtrack eval` per task of a Slurm job array:
#
#   sbatch --array=0-$((N-1)) cluster/eval_array.sbatch PIXTRACK RUNS N EVAL_ARGS...
#
# Task i runs `PIXTRACK eval EVAL_ARGS... --shard i/N --out RUNS/shard_i --reuse`: shard i of the sorted track list
# into its own run folder. Resubmitting the same array keeps the shards that finished and resumes the killed ones
# (--reuse: a partial folder made with this configuration is continued, its interrupted track tracked again from
# its first frame, so the result equals an uninterrupted run's). After the array (e.g. with
# `sbatch --dependency=afterok:<jobid>`): `pixtrack merge RUNS/shard_* --out RUNS/all`, then `pixtrack table`.
# Set --cpus-per-task (and RAYON_NUM_THREADS, which the tracker's thread pool reads) to the cores a task may use.
#SBATCH --job-name=pixtrack-eval
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: sbatch --array=0-<N-1> $0 PIXTRACK RUNS N EVAL_ARGS..." >&2; exit 2; }
pixtrack=$1 runs=$2 n=$3
shift 3
: "${SLURM_ARRAY_TASK_ID:?not in a job array (sbatch --array=...)}"
mkdir -p "$runs"
exec "$pixtrack" eval "$@" --shard "$SLURM_ARRAY_TASK_ID/$n" --out "$runs/shard_$SLURM_ARRAY_TASK_ID" --reuse
