#!/bin/bash
# One shard of a sharded build per array task: no MPI needed. Shard I of N computes the
# voxel chunks c with c % N == I and writes OUTPUT.shard-I-of-N.h5 beside the job's output.
# Submit with submit_sharded.sh, which also queues the merge; or by hand:
#   sbatch --array=0-15 jobs/slurm/array.sbatch JOB.toml
#SBATCH --job-name=graspmap-shard
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=16
#SBATCH --time=04:00:00
#SBATCH --output=graspmap-shard-%A_%a.log
set -euo pipefail
JOB=${1:?usage: sbatch --array=0-(N-1) array.sbatch JOB.toml}
GRASPMAP=${GRASPMAP:-graspmap}
: "${SLURM_ARRAY_TASK_ID:?not an array task: submit with sbatch --array=0-(N-1)}"
# I and N from the array's range, so that --array=0-15%4 (4 at a time) works too.
N=$((SLURM_ARRAY_TASK_MAX - SLURM_ARRAY_TASK_MIN + 1))
I=$((SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN))
"$GRASPMAP" build "$JOB" --shard "$I/$N" --threads "${SLURM_CPUS_PER_TASK:-0}"
