#!/bin/bash
# Queues a sharded build: an array of N shard tasks, then the merge once all succeeded.
#   bash jobs/slurm/submit_sharded.sh JOB.toml N [extra sbatch options for the array]
set -euo pipefail
JOB=${1:?usage: submit_sharded.sh JOB.toml N [sbatch options]}
N=${2:?usage: submit_sharded.sh JOB.toml N [sbatch options]}
shift 2
[[ "$N" =~ ^[1-9][0-9]*$ ]] || { echo "submit_sharded.sh: N = \"$N\"; need a positive integer" >&2; exit 2; }
HERE=$(cd "$(dirname "$0")" && pwd)
array=$(sbatch --parsable --array="0-$((N - 1))" "$@" "$HERE/array.sbatch" "$JOB")
array=${array%%;*}  # --parsable prints "id" or "id;cluster"
merge=$(sbatch --parsable --dependency="afterok:$array" "$HERE/merge.sbatch" "$JOB" "$N")
echo "shards: job $array (array 0-$((N - 1))); merge: job ${merge%%;*} (after all shards succeed)"
