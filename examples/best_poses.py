#!/usr/bin/env python3
"""The 10 poses of a graspability map that hold the most, and a plan of the best one.

    PYTHONPATH=build/python python3 examples/best_poses.py build/maps/default.h5

Ranks the map's poses by the weight it promises as liftable (safe_weight, Alg. 6 at
mu / friction_safety; max_weight in maps without it), prints them, then plans the best
pose again with the single-pose planner (graspmap.plan, as `graspmap plan`) and prints
its grasp. --hand and --object default to the map's own (a bundled hand; the object by
name, or ycb:NAME for a bundled YCB object).
"""
import argparse

import numpy as np

import graspmap


def object_of(meta, spec):
    if spec:
        return graspmap.Object(spec)
    try:
        return graspmap.Object(meta["object"])
    except graspmap.Error:
        return graspmap.Object("ycb:" + meta["object"])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("map")
    ap.add_argument("--hand", help="bundled hand name or sidecar (default: the map's hand)")
    ap.add_argument("--object", help="object spec (default: the map's object)")
    ap.add_argument("--top", type=int, default=10)
    args = ap.parse_args()

    m = graspmap.load_map(args.map)
    meta = m.meta
    poses = m.poses
    weight = poses.get("safe_weight", poses["max_weight"])
    best = np.argsort(-weight, kind="stable")[: args.top]
    print(f"{meta['hand']} on {meta['object']}: {m.num_poses} valid poses; the {len(best)} that hold the most:")
    print("  row   voxel  orient  weight_N  epsilon")
    for row in best:
        print(f"  {row:5d} {poses['voxel'][row]:6d} {poses['orientation'][row]:6d} {weight[row]:9.3f} {poses['epsilon'][row]:8.5f}")

    hand = graspmap.Hand(args.hand or meta["hand"])
    obj = object_of(meta, args.object)
    row = int(best[0])
    X_OP = m.pose_of(row)
    par = meta["parameters"]
    # The map's grasp parameters and the row's own seed replay the build's plan of it.
    p = graspmap.plan(hand, obj, X_OP, mu=par["mu"], cone_edges=par["cone_edges"], alpha=par["alpha"],
                      inclusion=par["inclusion"], friction_safety=par["friction_safety"] or 1.0, seed=m.plan_seed(row))
    print(f"\nplan of row {row} at p = {np.round(X_OP[:3, 3], 4)}: {p['status']}")
    if p["status"] == "ok":
        print(f"  epsilon {p['epsilon']:.5f}, max weight {p['max_weight_N']['torque_limited']:.3f} N, "
              f"safe {p['max_weight_N']['safe']:.3f} N (the map stores {weight[row]:.3f} N)")
        for g in p["goal"]:
            print(f"  {g['finger']:8s} contact {np.round(g['p'], 4)}  q = {np.round(g['q'], 3)}")


if __name__ == "__main__":
    main()
