#!/usr/bin/env bash
# The pictures in README.md and viewer/README.md, made by graspmap itself:
#   bash tools/make_pictures.sh [MAPS_DIR]
# Builds the maps it needs into MAPS_DIR (default build/maps; reused when present), then
# renders them with `graspmap view --png` (headless Chromium) into docs/images/.
#  - Fig. 4.4: dlr_hit2_like on the thesis cylinder, r = 2 cm, 122 x 12 orientations;
#    every valid voxel, then those with at least 30 % and 70 % of the maximal count.
#  - Fig. 4.5 / 4.6: dlr_hit2_like (five fingers) and dlr2_like (four) on the YCB mustard
#    bottle, coloured by count, mean rICR size and mean epsilon.
#  - A picked pose: the hand at its goal joints with its contacts.
set -euo pipefail
cd "$(dirname "$0")/.."
maps=${1:-build/maps}
gm=./build/cli/graspmap
out=docs/images
mkdir -p "$maps" "$out"

build() {  # build OUT ARGS...: a map, unless it exists
  local file=$1; shift
  [ -f "$file" ] || "$gm" build "$@" -o "$file"
}
build "$maps/cylinder_dlr_hit2_like.h5" jobs/examples/cylinder_dlr_hit2_like.toml
for hand in dlr_hit2_like dlr2_like; do
  build "$maps/mustard_$hand.h5" --hand "$hand" --object ycb:006_mustard_bottle --resolution 0.02 --k-z 122 --k-xy 12 --mu 0.5
done

size=720x540
cyl="$maps/cylinder_dlr_hit2_like.h5"
"$gm" view "$cyl" --png "$out/fig4_4_cylinder_all.png" --size $size --camera 30,15
"$gm" view "$cyl" --png "$out/fig4_4_cylinder_30.png" --size $size --camera 30,15 --min-share 0.3
"$gm" view "$cyl" --png "$out/fig4_4_cylinder_70.png" --size $size --camera 30,15 --min-share 0.7
for hand in dlr_hit2_like dlr2_like; do
  for color in count icr epsilon; do
    "$gm" view "$maps/mustard_$hand.h5" --png "$out/mustard_${hand}_$color.png" --size $size --camera 30,15 --color $color --min-share 0.3
  done
done
# The hand at a pose: the first pose of the voxel with the most valid orientations.
"$gm" export "$cyl" --csv "$maps/cylinder_poses.csv" >/dev/null
pose=$(awk -F, 'NR > 1 { n[$2]++; if (!($2 in first)) first[$2] = $1 }
  END { best = -1; for (v in n) if (n[v] > best || (n[v] == best && v + 0 < bv)) { best = n[v]; bv = v + 0; row = first[v] } print row }' "$maps/cylinder_poses.csv")
"$gm" view "$cyl" --png "$out/cylinder_pose_hand.png" --size $size --pose "$pose" --min-share 0.7 --camera 60,5,0.65
ls -la "$out"
