#!/bin/bash
# Times the reachability test of commit OLD against the working tree in one process
# (tools/ab_reachability/ab.cpp), after `cmake --build build` (the harness links the
# build's libraries). Usage: tools/ab_reachability.sh OLD [objects] [N list] [repeats]
set -euo pipefail
old=${1:?usage: tools/ab_reachability.sh OLD_COMMIT [objects] [N list] [repeats]}
shift
root=$(cd "$(dirname "$0")/.." && pwd)
b=$root/build
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# Each side's reachability.{h,cpp} in its own namespace.
copy() {  # copy NAME HEADER_TEXT SOURCE_TEXT
  sed "s/namespace graspmap::pipeline {/namespace graspmap::pipeline_$1 {/; s|}  // namespace graspmap::pipeline\$|}  // namespace graspmap::pipeline_$1|" <<<"$2" >"$work/reach_$1.h"
  sed "s/namespace graspmap::pipeline {/namespace graspmap::pipeline_$1 {/; s|#include \"graspmap/pipeline/reachability.h\"|#include \"reach_$1.h\"|" <<<"$3" >"$work/reach_$1.cpp"
}
copy old "$(git -C "$root" show "$old:pipeline/include/graspmap/pipeline/reachability.h")" \
  "$(git -C "$root" show "$old:pipeline/src/reachability.cpp")"
copy new "$(cat "$root/pipeline/include/graspmap/pipeline/reachability.h")" "$(cat "$root/pipeline/src/reachability.cpp")"
g++ -std=c++20 -O3 -DNDEBUG -DFMT_SHARED -I"$work" -I"$root/pipeline/include" -I"$root/core/include" \
  -I"$root/bench" -I"$root/hands/include" -I"$root/objects/include" -I"$b/core/generated" -isystem /usr/include/eigen3 \
  "$root/tools/ab_reachability/ab.cpp" "$work/reach_old.cpp" "$work/reach_new.cpp" -o "$work/ab" \
  -Wl,-rpath,"$b/pipeline:$b/objects:$b/hands:$b/core" "$b/pipeline/libgraspmap_pipeline.so" \
  "$b/objects/libgraspmap_objects.so" "$b/hands/libgraspmap_hands.so" "$b/core/libgraspmap_core.so" -lfmt -ltbb
"$work/ab" "$@"
