#!/bin/bash
# One MPI build over several nodes: one rank per node, all its cores as oneTBB threads.
# Rank 0 hands out voxel chunks, computes too, checkpoints every chunk and writes the map.
#   sbatch jobs/slurm/mpi.sbatch JOB.toml        (a job file or a job list)
# A failed or pre-empted run resumes from its checkpoints when submitted again.
#SBATCH --job-name=graspmap-mpi
#SBATCH --nodes=4
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=32
#SBATCH --time=04:00:00
#SBATCH --output=graspmap-mpi-%j.log
set -euo pipefail
JOB=${1:?usage: sbatch mpi.sbatch JOB.toml}
GRASPMAP=${GRASPMAP:-graspmap}
# OpenMPI's mpirun takes the ranks and nodes from the Slurm allocation.
# MPIRUN_ARGS: extra mpirun options (e.g. --bind-to none, which lets oneTBB use every core).
# shellcheck disable=SC2086
mpirun --bind-to none ${MPIRUN_ARGS:-} "$GRASPMAP" build "$JOB" --mpi --threads "${SLURM_CPUS_PER_TASK:-0}"
