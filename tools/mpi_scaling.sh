#!/usr/bin/env bash
# Wall time of one map build in several process layouts, median of R runs each:
#   bash tools/mpi_scaling.sh [JOB.toml] [R]
# Layouts: one process with 1 and 2 threads, and mpirun --mpi with 1 and 2 ranks of one
# thread each. Prints a Markdown table (docs/RESULTS.md) and checks that every map
# equals the first (graspmap map diff).
set -euo pipefail
cd "$(dirname "$0")/.."
JOB=${1:-jobs/examples/default.toml}
R=${2:-3}
G=./build/cli/graspmap
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
out=$(mktemp -d)
"$G" build "$JOB" -o "$out/warm.h5" --quiet >/dev/null  # workspace cache, page cache
layouts=("1 process, 1 thread|$G build $JOB --threads 1"
         "1 process, 2 threads|$G build $JOB --threads 2"
         "mpirun -np 1 --mpi, 1 thread|mpirun -np 1 $G build $JOB --mpi --threads 1"
         "mpirun -np 2 --mpi, 1 thread each|mpirun -np 2 $G build $JOB --mpi --threads 1"
         "mpirun -np 2 --bind-to none --mpi, 1 thread each|mpirun -np 2 --bind-to none $G build $JOB --mpi --threads 1")
echo "| layout | median wall [s] | runs [s] | speedup vs 1 process, 1 thread |"
echo "| --- | --- | --- | --- |"
base=""
for l in "${layouts[@]}"; do
  name=${l%%|*}
  cmd=${l#*|}
  times=()
  for ((i = 0; i < R; i++)); do
    rm -rf "$out/m.h5" "$out/m.h5.checkpoint"
    t0=$(date +%s.%N)
    $cmd -o "$out/m.h5" --quiet >/dev/null
    t1=$(date +%s.%N)
    times+=("$(awk "BEGIN {print $t1 - $t0}")")
    "$G" map diff "$out/warm.h5" "$out/m.h5" >/dev/null || { echo "$name: map differs" >&2; exit 1; }
  done
  median=$(printf '%s\n' "${times[@]}" | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
  [ -z "$base" ] && base=$median
  echo "| $name | $(printf %.1f "$median") | $(printf '%.1f ' "${times[@]}")| $(awk "BEGIN {printf \"%.2f\", $base / $median}") |"
done
rm -rf "$out"
