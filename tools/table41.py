#!/usr/bin/env python3
"""Reproduces thesis Table 4.1 (dlr_hit2_like on the thesis cylinder) and prints it as
Markdown beside the thesis's numbers.

    python3 tools/table41.py [--build] [--columns 4-9] [--dir build/table41] [--graspmap build/cli/graspmap]
    python3 tools/table41.py --causes [--resolutions 3,2] [--dir build/table41]

--build runs `graspmap build` on jobs/table41/colN.toml (resumable; existing maps are
kept); without it, the maps already in --dir are tabulated.

--causes tests the two likely causes of our halved-k_z maps losing more valid poses than
our halved-k_xy ones, the opposite of the thesis (per resolution, columns 7-9 for 3 cm
and 4-6 for 2 cm; it builds what is missing):
- nesting: our 122 x 6 rolls are a subset of the 122 x 12 ones (every other roll), but
  our 62 directions (5 latitude rings of 12) are not a subset of the 122 (10 rings of 12).
  The 122 x 12 map's valid poses whose direction keeps every other longitude of its 10
  rings (10 x 6 + 2 poles = 62 directions, a nested set) are what a nested 62 x 12 map
  holds, up to the random initial grasps; its poses of even rolls, the 122 x 6 map;
- the point shell: the three maps rebuilt at 2.36 mm spacing, 2,616 points as the
  thesis's (ours: 3 mm, 1,619), in --dir/shell2616.
"""
import argparse
import csv
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
# Thesis Table 4.1, columns 1-9 (as printed).
THESIS = {
    "resolution": [0.01] * 3 + [0.02] * 3 + [0.03] * 3,
    "voxels": [132055] * 3 + [18125] * 3 + [5491] * 3,
    "k_z": [122, 122, 62] * 3,
    "k_xy": [12, 6, 12] * 3,
    "poses_per_voxel": [1464, 744, 744] * 3,
    "potential_poses": [193328520, 96664260, 96664260, 26535000, 13267500, 13267500, 8038824, 4019412, 4019412],
    "valid_fc_poses": [107666, 59424, 66232, 13455, 8792, 9272, 4077, 2720, 2848],
    "voxels_with_valid_poses": [29568, 26200, 28000, 3588, 3800, 3728, 1135, 1216, 1216],
    "max_valid_per_voxel": [18, 9, 10, 20, 9, 10, 16, 8, 9],
    "mean_valid_per_voxel": [3.64, 2.27, 2.37, 3.75, 2.31, 2.49, 3.59, 2.24, 2.34],
    "std_valid_per_voxel": [2.65, 1.48, 1.60, 2.66, 1.47, 1.67, 2.55, 1.34, 1.63],
}


def columns(text):
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def build(graspmap, job, h5, spacing=None):
    if h5.exists():
        return
    h5.parent.mkdir(parents=True, exist_ok=True)
    text = job.read_text()
    if spacing is not None:
        text += f"\n[object_params]\npoint_spacing = {spacing}\n"
    with tempfile.NamedTemporaryFile("w", suffix=".toml", dir=h5.parent, delete=False) as f:
        f.write(text)
    try:
        subprocess.run([graspmap, "build", f.name, "-o", str(h5), "--quiet"], check=True)
    finally:
        pathlib.Path(f.name).unlink()


def valid_poses(graspmap, h5):
    r = subprocess.run([graspmap, "stats", str(h5), "--json"], check=True, capture_output=True, text=True)
    return json.loads(r.stdout)["table_4_1"]["valid_fc_poses"]


def subset_counts(graspmap, h5, k_xy=12):
    """Valid poses of a 122 x k_xy map in its nested subsets: (all, even rolls, every other longitude)."""
    with tempfile.TemporaryDirectory() as d:
        out = pathlib.Path(d) / "poses.csv"
        subprocess.run([graspmap, "export", str(h5), "--csv", str(out)], check=True, capture_output=True)
        rows = list(csv.DictReader(out.open()))
    total = even_roll = every_other_longitude = 0
    for r in rows:
        o = int(r["orientation"])
        direction, roll = divmod(o, k_xy)
        total += 1
        even_roll += roll % 2 == 0
        # Direction 0 and 121 are the poles; 1..120 are 10 rings of 12 longitudes.
        every_other_longitude += direction in (0, 121) or (direction - 1) % 12 % 2 == 0
    return total, even_roll, every_other_longitude


def causes(args):
    out = pathlib.Path(args.dir)
    first = {3: 7, 2: 4, 1: 1}
    print("| r [m] | map | valid FC poses: 122 x 12 | 122 x 6 | 62 x 12 | 62 x 12 / 122 x 6 |")
    print("| --- " * 6 + "|")
    for r_cm in [int(x) for x in args.resolutions.split(",")]:
        c = first[r_cm]
        jobs = [ROOT / "jobs" / "table41" / f"col{c + k}.toml" for k in range(3)]
        t = [THESIS["valid_fc_poses"][c - 1 + k] for k in range(3)]
        print(f"| 0.0{r_cm} | thesis | {t[0]:,} | {t[1]:,} | {t[2]:,} | {t[2] / t[1]:.2f} |")
        maps = [out / f"col{c + k}.h5" for k in range(3)]
        for job, h5 in zip(jobs, maps):
            build(args.graspmap, job, h5)
        v = [valid_poses(args.graspmap, h5) for h5 in maps]
        print(f"| 0.0{r_cm} | ours (5 rings of 12 for 62) | {v[0]:,} | {v[1]:,} | {v[2]:,} | {v[2] / v[1]:.2f} |")
        total, even, nested = subset_counts(args.graspmap, maps[0])
        print(f"| 0.0{r_cm} | ours, nested subsets of the 122 x 12 map | {total:,} | {even:,} | {nested:,} | {nested / even:.2f} |")
        shell = [out / "shell2616" / f"col{c + k}.h5" for k in range(3)]
        for job, h5 in zip(jobs, shell):
            build(args.graspmap, job, h5, spacing=0.00236)
        w = [valid_poses(args.graspmap, h5) for h5 in shell]
        print(f"| 0.0{r_cm} | ours, 2,616 shell points | {w[0]:,} | {w[1]:,} | {w[2]:,} | {w[2] / w[1]:.2f} |")
        total, even, nested = subset_counts(args.graspmap, shell[0])
        print(f"| 0.0{r_cm} | ours, 2,616 points, nested subsets | {total:,} | {even:,} | {nested:,} | {nested / even:.2f} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--causes", action="store_true")
    ap.add_argument("--resolutions", default="3,2", help="--causes: resolutions in cm, of 3, 2, 1")
    ap.add_argument("--build", action="store_true")
    ap.add_argument("--columns", default="1-9")
    ap.add_argument("--dir", default=str(ROOT / "build" / "table41"))
    ap.add_argument("--graspmap", default=str(ROOT / "build" / "cli" / "graspmap"))
    args = ap.parse_args()
    if args.causes:
        causes(args)
        return
    out = pathlib.Path(args.dir)
    out.mkdir(parents=True, exist_ok=True)
    cols = columns(args.columns)
    ours = {}
    for c in cols:
        h5 = out / f"col{c}.h5"
        if args.build and not h5.exists():
            subprocess.run([args.graspmap, "build", str(ROOT / "jobs" / "table41" / f"col{c}.toml"), "-o", str(h5), "--quiet"],
                           check=True)
        if not h5.exists():
            continue
        r = subprocess.run([args.graspmap, "stats", str(h5), "--json"], check=True, capture_output=True, text=True)
        ours[c] = json.loads(r.stdout)["table_4_1"]
    if not ours:
        sys.exit(f"no maps in {out}; run with --build")

    def num(v):
        return f"{v:,}" if isinstance(v, int) else f"{v:g}"

    # One row per column of Table 4.1; each cell is "thesis / ours".
    print("| column | r [m] | k_z x k_xy | voxels n_c | poses per voxel | potential poses | valid FC poses "
          "| voxels with valid poses | max valid per voxel | mean (std) valid per voxel |")
    print("| --- " * 10 + "|")
    for c, o in ours.items():
        i = c - 1
        t = {k: v[i] for k, v in THESIS.items()}
        cells = [str(c), f"{t['resolution']:g}", f"{t['k_z']} x {t['k_xy']}"]
        for key in ("voxels", "poses_per_voxel", "potential_poses", "valid_fc_poses", "voxels_with_valid_poses",
                    "max_valid_per_voxel"):
            cells.append(f"{num(t[key])} / {num(o[key])}")
        cells.append(f"{t['mean_valid_per_voxel']:.2f} ({t['std_valid_per_voxel']:.2f}) / "
                     f"{o['mean_valid_per_voxel']:.2f} ({o['std_valid_per_voxel']:.2f})")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
