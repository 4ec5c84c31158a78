#!/bin/bash
# Joins the N shards of every job in JOB.toml into its map (after array.sbatch).
#   sbatch --dependency=afterok:ARRAY_JOB_ID jobs/slurm/merge.sbatch JOB.toml N
#SBATCH --job-name=graspmap-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --output=graspmap-merge-%j.log
set -euo pipefail
JOB=${1:?usage: sbatch merge.sbatch JOB.toml N}
N=${2:?usage: sbatch merge.sbatch JOB.toml N}
GRASPMAP=${GRASPMAP:-graspmap}
"$GRASPMAP" merge --job "$JOB" --shards "$N"
