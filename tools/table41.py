#!/usr/bin/env python3
"""Reproduces thesis Table 4.1 (dlr_hit2_like on the thesis cylinder) and prints it as
Markdown beside the thesis's numbers.

    python3 tools/table41.py [--build] [--columns 4-9] [--dir build/table41] [--graspmap build/cli/graspmap]

--build runs `graspmap build` on jobs/table41/colN.toml (resumable; existing maps are
kept); without it, the maps already in --dir are tabulated.
"""
import argparse
import json
import pathlib
import subprocess
import sys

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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", action="store_true")
    ap.add_argument("--columns", default="1-9")
    ap.add_argument("--dir", default=str(ROOT / "build" / "table41"))
    ap.add_argument("--graspmap", default=str(ROOT / "build" / "cli" / "graspmap"))
    args = ap.parse_args()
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
