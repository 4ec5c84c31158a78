#!/usr/bin/env python3
"""A Python client of the graspmap query server (server/README.md).

Stubs are generated from server/proto/graspmap/v1/graspmap.proto with protoc and
Debian's grpc_python_plugin (packages protobuf-compiler, protobuf-compiler-grpc,
python3-grpcio, python3-protobuf) into a directory of your choice:

    /usr/bin/python3 server/clients/python/graspmap_client.py --server 127.0.0.1:50051 \
        --stubs /tmp/graspmap_stubs

prints the served maps and rates one target pose for a hand 0.4 m from the first map's
object, moving towards it; `--scene FILE` (a JSON scene, server/README.md "Scenes") rates
it with the object on that table among those obstacles.
"""
import argparse
import math
import pathlib
import subprocess
import sys

PROTO_ROOT = pathlib.Path(__file__).resolve().parents[2] / "proto"


def generate_stubs(out_dir, proto_root=PROTO_ROOT, protos=("graspmap/v1/graspmap.proto",)):
    """protoc + grpc_python_plugin into out_dir; returns out_dir, ready for sys.path."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    subprocess.run(["protoc", f"--proto_path={proto_root}", f"--python_out={out}", f"--grpc_python_out={out}",
                    "--plugin=protoc-gen-grpc_python=/usr/bin/grpc_python_plugin", *protos], check=True)
    for d in out.rglob("*"):
        if d.is_dir():
            (d / "__init__.py").touch()
    return out


def load(stubs_dir):
    """Imports the generated modules: returns (graspmap_pb2, graspmap_pb2_grpc)."""
    sys.path.insert(0, str(stubs_dir))
    from graspmap.v1 import graspmap_pb2, graspmap_pb2_grpc  # noqa: E402
    return graspmap_pb2, graspmap_pb2_grpc


def approach_request(pb, map_id, distance=0.4):
    """A hand `distance` m out along +y of the object at the world origin, palm facing it
    (approach axis -y), moving towards it at 0.1 m/s."""
    r = pb.RateTargetPoseRequest(map_id=map_id)
    r.X_WO.q.w = 1.0
    r.gravity_W.z = -1.0
    r.X_WE.p.y = distance
    s = math.sqrt(0.5)
    r.X_WE.q.w, r.X_WE.q.x = s, -s
    r.R_init_W.w, r.R_init_W.x = s, -s
    r.v_user_W.y = -0.1
    r.max_candidates = 3
    return r


def scene_from_json(pb, scene):
    """A graspmap.v1.Scene from the JSON scene format of `graspmap query --scene`
    (a dict: planes [{n_W, offset}], boxes [{X_WB: {p, q_wxyz}, half_extents}],
    approach_distance)."""
    out = pb.Scene()
    for p in scene.get("planes", []):
        plane = out.planes.add()
        plane.n_W.x, plane.n_W.y, plane.n_W.z = p["n_W"]
        plane.offset = p["offset"]
    for b in scene.get("boxes", []):
        box = out.boxes.add()
        box.X_WB.p.x, box.X_WB.p.y, box.X_WB.p.z = b["X_WB"]["p"]
        box.X_WB.q.w, box.X_WB.q.x, box.X_WB.q.y, box.X_WB.q.z = b["X_WB"].get("q_wxyz", [1, 0, 0, 0])
        box.half_extents.x, box.half_extents.y, box.half_extents.z = b["half_extents"]
    if "approach_distance" in scene:
        out.approach_distance = scene["approach_distance"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--server", default="127.0.0.1:50051")
    ap.add_argument("--stubs", default="/tmp/graspmap_python_stubs")
    ap.add_argument("--scene", help="JSON scene file (planes and boxes in the world)")
    args = ap.parse_args()
    import grpc
    pb, rpc = load(generate_stubs(args.stubs))
    stub = rpc.GraspMapStub(grpc.insecure_channel(args.server))
    maps = stub.ListMaps(pb.ListMapsRequest(), timeout=5).maps
    for m in maps:
        print(f"{m.map_id}: {m.valid_poses} valid poses in {m.voxels} voxels ({m.file})")
    if not maps:
        return
    request = approach_request(pb, maps[0].map_id)
    if args.scene:
        import json
        request.scene.CopyFrom(scene_from_json(pb, json.loads(pathlib.Path(args.scene).read_text())))
    r = stub.RateTargetPose(request, timeout=5)
    print(f"{pb.Reason.Name(r.reason)}: {r.candidate_count} candidates, {r.scene_skipped} skipped for the scene")
    if r.reason == pb.TARGET_FOUND:
        p = r.X_WT.p
        print(f"target ({p.x:.3f}, {p.y:.3f}, {p.z:.3f}), lambda {getattr(r, 'lambda'):.4g}, "
              f"epsilon {r.grasp.epsilon:.4f}, "
              f"{len(r.grasp.contacts)} contacts")


if __name__ == "__main__":
    main()
