#!/usr/bin/env bash
# Per-hand figures for docs/RESULTS.md: 1 mm workspace build (time, peak memory, cache
# size, convergence), cache-hit load, and a map build on the YCB soup can (r = 3 cm,
# 26 x 6 orientations; evaluated poses/s and peak memory), every bundled hand.
#   bash tools/measure_hands.sh [HAND ...] > table.md   (after cmake --build build)
# Uses a fresh cache directory, so every workspace is built once here.
set -euo pipefail
cd "$(dirname "$0")/.."
gm=./build/cli/graspmap
hands=("$@")
[ ${#hands[@]} -gt 0 ] || hands=(dlr_hit2_like dlr2_like allegro_hand_right barrett_bh282 schunk_sdh shadow_hand_right)
cache=$(mktemp -d)
out=$(mktemp -d)
trap 'rm -rf "$cache" "$out"' EXIT
echo "| hand | workspace build [s] | build peak RSS [MB] | cache [MB] | converged (refined fingers) | cache-hit load [s] | map: evaluated poses/s | map peak RSS [MB] | valid poses |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for h in "${hands[@]}"; do
  /usr/bin/time -f "%M" -o "$out/ws.rss" $gm workspace "$h" --cache-dir "$cache" --json > "$out/ws.json" 2> "$out/ws.err" || { cat "$out/ws.err" >&2; exit 1; }
  $gm workspace "$h" --cache-dir "$cache" --json > "$out/hit.json"
  /usr/bin/time -f "%M" -o "$out/map.rss" $gm build --hand "$h" --object ycb:005_tomato_soup_can --resolution 0.03 --k-z 26 --k-xy 6 \
    --cache-dir "$cache" -o "$out/map.h5" --json --quiet > "$out/map.json" 2> "$out/map.err" || { cat "$out/map.err" >&2; exit 1; }
  python3 - "$h" "$out" <<'PY'
import json, sys, pathlib
h, d = sys.argv[1], pathlib.Path(sys.argv[2])
ws = json.loads((d / "ws.json").read_text()); hit = json.loads((d / "hit.json").read_text())
m = json.loads((d / "map.json").read_text())
rss = lambda f: int((d / f).read_text().split()[-1]) / 1024
conv = all(f["converged"] for f in ws["fingers"]); refined = sum(f["refine_rounds"] > 0 for f in ws["fingers"])
size = pathlib.Path(ws["cache_file"]).stat().st_size / 1e6
res = m[0] if isinstance(m, list) else m
rate = res["evaluated_poses"] / res["compute_seconds"]; valid = res["stats"]["valid"]
print(f"| {h} | {ws['build_seconds']:.1f} | {rss('ws.rss'):.0f} | {size:.1f} | {'yes' if conv else 'no'} ({refined} of {len(ws['fingers'])}) | "
      f"{hit['seconds']:.2f} | {rate:,.0f} | {rss('map.rss'):.0f} | {valid} |")
PY
done
