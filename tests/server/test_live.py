#!/usr/bin/env python3
"""The query server, live (issue 7): `graspmap serve` on 127.0.0.1 with an ephemeral
port, every RPC called through stubs generated with protoc and grpc_python_plugin
(streaming, health and reflection listing included), bad requests answered with
INVALID_ARGUMENT naming the field, unknown maps with NOT_FOUND, deadlines honoured, maps
reloaded by RPC and by SIGHUP (a broken file keeps the old maps served), SIGTERM a
graceful stop; and the Python client example run against it."""
import json
import math
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "support"))
from checks import check, finish  # noqa: E402
import time

EXE = sys.argv[1]
SOURCE = pathlib.Path(sys.argv[2])
sys.path.insert(0, str(SOURCE / "server" / "clients" / "python"))
import graspmap_client  # noqa: E402
import grpc  # noqa: E402

tmp = pathlib.Path(tempfile.mkdtemp(prefix="graspmap_live_"))
env = dict(os.environ, GRASPMAP_CACHE_DIR=str(tmp / "cache"))



def build(out, seed):
    return subprocess.run([EXE, "build", "--hand", "dlr_hit2_like", "--object", "cylinder", "--resolution", "0.03", "--k-z",
                           "26", "--k-xy", "6", "--workspace-resolution", "0.002", "--seed", str(seed), "-o", str(out),
                           "--quiet"], env=env, capture_output=True, text=True, timeout=300)


r = build(tmp / "map.h5", 1)
check("build map", r.returncode == 0, r.stderr[-300:])
stubs = graspmap_client.generate_stubs(tmp / "stubs")
graspmap_client.generate_stubs(tmp / "stubs", SOURCE / "tests" / "server" / "protos", ("health_min.proto", "reflection_min.proto"))
pb, rpc = graspmap_client.load(stubs)
import health_min_pb2 as hpb  # noqa: E402
import health_min_pb2_grpc as hrpc  # noqa: E402
import reflection_min_pb2 as rpb  # noqa: E402
import reflection_min_pb2_grpc as rrpc  # noqa: E402

server = subprocess.Popen([EXE, "serve", "--allow-reload", "--map", str(tmp / "map.h5"), "--map", f"alias={tmp / 'map.h5'}", "--listen",
                           "127.0.0.1:0"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
line = server.stdout.readline()
check("serve starts", "listening on 127.0.0.1:" in line, line + (server.stderr.read() if server.poll() is not None else ""))
address = line.split("listening on ")[1].split(";")[0].strip()
channel = grpc.insecure_channel(address)
stub = rpc.GraspMapStub(channel)
MAP = "dlr_hit2_like/cylinder"


def code(fn):
    try:
        fn()
        return grpc.StatusCode.OK, ""
    except grpc.RpcError as e:
        return e.code(), e.details()


maps = stub.ListMaps(pb.ListMapsRequest(), timeout=5).maps
check("ListMaps", sorted(m.map_id for m in maps) == ["alias", MAP] and all(m.valid_poses > 0 for m in maps), str(maps))
info = stub.GetMapInfo(pb.GetMapInfoRequest(map_id=MAP), timeout=5)
check("GetMapInfo", info.summary.k_z == 26 and len(info.finger_names) == 5 and info.d1 > 0 and info.d2 > 0
      and info.box_max_O.z > info.box_min_O.z, str(info)[:300])

req = graspmap_client.approach_request(pb, MAP)
res = stub.RateTargetPose(req, timeout=5)
check("RateTargetPose", res.reason == pb.TARGET_FOUND and res.candidate_count > 0 and res.rank == 1
      and 0 < getattr(res, "lambda") <= 1 and len(res.grasp.contacts) >= 2 and len(res.grasp.q_goal) == 15
      and len(res.candidates) == min(3, res.candidate_count) and res.candidates[0].grasp.voxel == res.grasp.voxel,
      str(res)[:400])
q = subprocess.run([EXE, "query", "--server", address, "--map", MAP, "--hand-pose",
                    f"0 0.4 0 {math.sqrt(0.5)} {-math.sqrt(0.5)} 0 0", "--velocity", "0,-0.1,0", "--json"],
                   capture_output=True, text=True, timeout=30)
qj = json.loads(q.stdout) if q.returncode == 0 else {}
check("graspmap query agrees", qj.get("target", {}).get("voxel") == res.grasp.voxel
      and abs(qj["target"]["lambda"] - getattr(res, "lambda")) < 1e-12, q.stdout[:300] + q.stderr)
# --candidates N lists them in text too (issue 24), one row each, ranked.
q = subprocess.run([EXE, "query", "--server", address, "--map", MAP, "--hand-pose",
                    f"0 0.4 0 {math.sqrt(0.5)} {-math.sqrt(0.5)} 0 0", "--velocity", "0,-0.1,0", "--candidates", "3"],
                   capture_output=True, text=True, timeout=30)
rows = [l.split() for l in q.stdout.splitlines() if l.strip()[:1].isdigit()]
count = int(q.stdout.split()[1]) if q.returncode == 0 else -1
check("graspmap query --candidates text", q.returncode == 0 and "rank" in q.stdout and count >= 1
      and [r[0] for r in rows] == [str(k) for k in range(1, min(3, count) + 1)] and rows[0][7] == str(qj["target"]["voxel"]),
      q.stdout[-600:] + q.stderr)

# f3 under another gravity (issue 21): the server's weight along the request's gravity,
# recomputed from the map's /hand, against `graspmap plan --gravity` at the same pose with
# the seed the build used (`map pose` prints it), within 1 %. The map's own gravity gives
# the stored weight back.
# f3 uses the map's liftable promise, safe_weight, unless the request asks for max_weight
# (issue 39); the reply says which.
check("the map's gravity serves the stored weight", all(c.grasp.weight_N == c.grasp.safe_weight_N for c in res.candidates)
      and res.grasp.weight_N == res.grasp.safe_weight_N and res.grasp.HasField("safe_weight_N")
      and res.grasp.safe_weight_N < res.grasp.max_weight_N and res.weight_used == pb.SAFE_WEIGHT, str(res)[:300])
as_max = graspmap_client.approach_request(pb, MAP)
as_max.weight = pb.MAX_WEIGHT
as_max.max_candidates = 4
res_max = stub.RateTargetPose(as_max, timeout=30)
check("weight = MAX_WEIGHT serves max_weight", res_max.weight_used == pb.MAX_WEIGHT
      and all(c.grasp.weight_N == c.grasp.max_weight_N for c in res_max.candidates), str(res_max)[:300])
# min_weight_N filters RateTargetPose's candidates: the target then holds at least it,
# and a bound above every candidate answers BELOW_MIN_WEIGHT.
floor = sorted(c.grasp.weight_N for c in res.candidates)[len(res.candidates) // 2] if res.candidates else 0.0
heavy = graspmap_client.approach_request(pb, MAP)
heavy.min_weight_N = floor
heavy.max_candidates = 4
res_heavy = stub.RateTargetPose(heavy, timeout=30)
heavier = graspmap_client.approach_request(pb, MAP)
heavier.min_weight_N = 1e5
res_heavier = stub.RateTargetPose(heavier, timeout=30)
check("RateTargetPose min_weight_N", floor > 0 and res_heavy.reason == pb.TARGET_FOUND and res_heavy.grasp.weight_N >= floor
      and all(c.grasp.weight_N >= floor for c in res_heavy.candidates) and res_heavy.below_min_weight > 0
      and res_heavier.reason == pb.BELOW_MIN_WEIGHT and res_heavier.below_min_weight == res_heavier.candidate_count,
      f"floor {floor}: {str(res_heavy)[:200]} / {str(res_heavier)[:200]}")
sideways = graspmap_client.approach_request(pb, MAP)
sideways.gravity_W.x, sideways.gravity_W.y, sideways.gravity_W.z = 0.6, 0.0, -0.8
sideways.max_candidates = 4
side = stub.RateTargetPose(sideways, timeout=30)
side_candidates, seen_poses = [], set()
for x, y, z in [(0, 0.06, 0), (0.06, 0, 0), (-0.06, 0, 0), (0, -0.06, 0), (0, 0.05, 0.06), (0, 0.05, -0.06), (0.05, 0.05, 0)]:
    at = pb.GraspsNearRequest(map_id=MAP, X_WO=sideways.X_WO, gravity_W=sideways.gravity_W, X_WE=sideways.X_WE,
                              R_init_W=sideways.R_init_W, max_candidates=2)
    at.X_WE.p.x, at.X_WE.p.y, at.X_WE.p.z = x, y, z
    for c in list(stub.GraspsNear(at, timeout=30).candidates) + (list(side.candidates) if not side_candidates else []):
        if (c.grasp.voxel, c.grasp.orientation) not in seen_poses:
            seen_poses.add((c.grasp.voxel, c.grasp.orientation))
            side_candidates.append(c)
rows = {}
for row in range(0, 100000):
    mp = subprocess.run([EXE, "map", "pose", str(tmp / "map.h5"), str(row), "--json"], capture_output=True, text=True, timeout=30)
    if mp.returncode != 0:
        break
    pj = json.loads(mp.stdout)
    rows[(pj["voxel"], pj["orientation"])] = pj
    if all((c.grasp.voxel, c.grasp.orientation) in rows for c in side_candidates):
        break
compared, worst = 0, 0.0
for c in side_candidates:
    pj = rows.get((c.grasp.voxel, c.grasp.orientation))
    if pj is None:
        continue
    X = pj["X_OP"]
    pose = " ".join(str(v) for v in X["p"] + X["q_wxyz"])
    # The world is the object frame here (X_WO = identity).
    pl = subprocess.run([EXE, "plan", "--hand", "dlr_hit2_like", "--object", "cylinder", "--resolution", "0.002", "--pose", pose,
                         "--plan-seed", str(pj["plan_seed"]), "--gravity", "0.6,0,-0.8", "--json"], env=env,
                        capture_output=True, text=True, timeout=120)
    plj = json.loads(pl.stdout) if pl.returncode == 0 else {}
    planned = (plj.get("max_weight_N") or {}).get("safe")  # the served weight is safe_weight by default
    planned = float("nan") if planned is None else planned
    rel = abs(c.grasp.weight_N - planned) / max(planned, 1e-9)
    worst = max(worst, rel if rel == rel else float("inf"))
    compared += 1
check("weight under another gravity matches graspmap plan --gravity within 1 %", compared >= 5 and worst <= 0.01
      and any(abs(c.grasp.weight_N - c.grasp.safe_weight_N) > 0.02 * c.grasp.safe_weight_N for c in side_candidates),
      f"compared {compared}, worst relative difference {worst:.2e}; " +
      str([(c.grasp.weight_N, c.grasp.max_weight_N) for c in side_candidates]))
print(f"weight under gravity (0.6, 0, -0.8) against graspmap plan --gravity: {compared} poses, worst relative difference {worst:.2e}")

# A scene over RPC and from `graspmap query --scene` (issue 21): the table under the object.
scene_file = SOURCE / "server" / "scenes" / "table_10_boxes.json"
q = subprocess.run([EXE, "query", "--server", address, "--map", MAP, "--hand-pose", f"0 0 -0.4 1 0 0 0", "--velocity", "0,0,0.1",
                    "--scene", str(scene_file), "--candidates", "3", "--json"], capture_output=True, text=True, timeout=30)
qj = json.loads(q.stdout) if q.returncode == 0 else {}
check("graspmap query --scene", q.returncode == 0 and "scene_skipped" in qj, q.stdout[:300] + q.stderr)
(tmp / "bad_scene.json").write_text('{"planes": [{"n_W": [0, 0, 2], "offset": 0}]}')
q = subprocess.run([EXE, "query", "--server", address, "--map", MAP, "--hand-pose", "0 0 -0.4 1 0 0 0", "--scene",
                    str(tmp / "bad_scene.json")], capture_output=True, text=True, timeout=30)
check("a bad scene is INVALID_ARGUMENT naming the field", q.returncode != 0 and "INVALID_ARGUMENT" in q.stderr
      and "scene.planes[0].n_W = (0, 0, 2) has norm 2; need a unit normal" in q.stderr, q.stderr)
(tmp / "typo_scene.json").write_text('{"plane": []}')
q = subprocess.run([EXE, "query", "--server", address, "--map", MAP, "--hand-pose", "0 0 -0.4 1 0 0 0", "--scene",
                    str(tmp / "typo_scene.json")], capture_output=True, text=True, timeout=30)
check("a scene file's unknown key is named", q.returncode != 0 and 'unknown key "plane"' in q.stderr, q.stderr)

away = graspmap_client.approach_request(pb, MAP)
away.v_user_W.y = 0.1
check("retracting keeps the target", stub.RateTargetPose(away, timeout=5).reason == pb.OUTSIDE_MOVING_AWAY, "")

# Streaming: 300 requests, replies in order with their ids.
def requests(n, bad_at=None):
    for i in range(n):
        r = graspmap_client.approach_request(pb, MAP, 0.3 + 0.001 * i)
        r.request_id = i
        if i == bad_at:
            r.X_WE.p.x = float("nan")
        yield r


ids = [r.request_id for r in stub.StreamRate(requests(300), timeout=30)]
check("StreamRate", ids == list(range(300)), str(ids[:10]))
c, d = code(lambda: list(stub.StreamRate(requests(20, bad_at=7), timeout=30)))
check("StreamRate bad request", c == grpc.StatusCode.INVALID_ARGUMENT and "request_id 7: X_WE.p.x = nan" in d, f"{c} {d}")

near = pb.GraspsNearRequest(map_id=MAP, X_WO=req.X_WO, gravity_W=req.gravity_W, X_WE=req.X_WE, R_init_W=req.R_init_W)
near.X_WE.p.y = 0.06
gn = stub.GraspsNear(near, timeout=5)
check("GraspsNear", len(gn.candidates) > 0 and [c.rank for c in gn.candidates] == list(range(1, len(gn.candidates) + 1))
      and all(c.grasp.voxel == gn.voxel for c in gn.candidates), str(gn)[:300])
filtered = pb.GraspsNearRequest()
filtered.CopyFrom(near)
filtered.required_fingers.append("thumb")
filtered.min_weight_N = 0.5
fg = stub.GraspsNear(filtered, timeout=5)
check("GraspsNear filters", all(c.grasp.weight_N >= 0.5 and any(k.finger == "thumb" for k in c.grasp.contacts) for c in fg.candidates)
      and len(fg.candidates) <= len(gn.candidates), str(fg)[:300])
filtered.required_fingers.append("pinky")
st, msg = code(lambda: stub.GraspsNear(filtered, timeout=5))
check("an unknown required finger is INVALID_ARGUMENT naming it", st == grpc.StatusCode.INVALID_ARGUMENT
      and 'required_fingers: "pinky" is not a finger of map' in msg, msg)
huge_cone = pb.GraspsNearRequest()
huge_cone.CopyFrom(near)
huge_cone.approach_cone.axis_W.x, huge_cone.approach_cone.max_angle_deg = 1e200, 30.0
st, msg = code(lambda: stub.GraspsNear(huge_cone, timeout=5))
check("an approach-cone axis of 1e200 is refused, not read as (0, 0, 0)", st == grpc.StatusCode.INVALID_ARGUMENT
      and "approach_cone.axis_W = (1e+200, 0, 0); need coordinates within +-1e+06" in msg, msg)
check("Ping", code(lambda: stub.Ping(pb.PingRequest(), timeout=5))[0] == grpc.StatusCode.OK, "")

health = hrpc.HealthStub(channel).Check(hpb.HealthCheckRequest(), timeout=5)
check("health", health.status == hpb.HealthCheckResponse.SERVING, str(health))
listing = list(rrpc.ServerReflectionStub(channel).ServerReflectionInfo(iter([rpb.ServerReflectionRequest(list_services="")]),
                                                                        timeout=5))
names = [s.name for s in listing[0].list_services_response.service] if listing else []
check("reflection lists the services", "graspmap.v1.GraspMap" in names and "grpc.health.v1.Health" in names, str(names))

# Bad requests name the field.
def bad(mutate):
    r = graspmap_client.approach_request(pb, MAP)
    mutate(r)
    return code(lambda: stub.RateTargetPose(r, timeout=5))


for name, mutate, expect in [
        ("NaN", lambda r: setattr(r.X_WE.p, "x", float("nan")), "X_WE.p.x = nan; need a finite number"),
        ("Inf", lambda r: setattr(r.v_user_W, "z", float("inf")), "v_user_W.z = inf; need a finite number"),
        ("non-unit quaternion", lambda r: setattr(r.R_init_W, "w", 2.0), "R_init_W has norm"),
        ("unset object pose", lambda r: r.X_WO.q.Clear(), "X_WO.q has norm 0"),
        ("zero gravity", lambda r: r.gravity_W.Clear(), "gravity_W = (0, 0, 0); need a non-zero vector"),
        ("negative weight", lambda r: setattr(r, "w5", -1.0), "w5 = -1; need 0..1000000"),
        ("empty map id", lambda r: setattr(r, "map_id", ""), "map_id is empty"),
        ("unknown weight kind", lambda r: setattr(r, "weight", 7), "weight = 7; need SAFE_WEIGHT (1) or MAX_WEIGHT (2)"),
        ("negative min weight", lambda r: setattr(r, "min_weight_N", -2.0), "min_weight_N = -2; need 0..1000000")]:
    c, d = bad(mutate)
    check(f"INVALID_ARGUMENT {name}", c == grpc.StatusCode.INVALID_ARGUMENT and expect in d, f"{c} {d}")
c, d = bad(lambda r: setattr(r, "map_id", "nope"))
check("NOT_FOUND", c == grpc.StatusCode.NOT_FOUND and '"nope"' in d, f"{c} {d}")
def slow_requests():
    for r in requests(10):
        yield r
        time.sleep(0.2)


t0 = time.time()
c, _ = code(lambda: list(stub.StreamRate(slow_requests(), timeout=0.5)))
check("deadline ends a stream", c == grpc.StatusCode.DEADLINE_EXCEEDED and time.time() - t0 < 1.5, f"{c} {time.time() - t0:.2f} s")

# Reloads: by RPC, and by SIGHUP after the file changed; a broken file keeps the old maps.
created = info.created_utc
time.sleep(1.1)
check("rebuild", build(tmp / "map2.h5", 2).returncode == 0, "")
shutil.copy(tmp / "map2.h5", tmp / "map.h5")
# A stream in flight across the reload keeps being answered (it holds the old maps).
import threading  # noqa: E402
in_flight = {}


def paced(n):
    for r in requests(n):
        yield r
        time.sleep(0.05)


def stream_in_flight():
    try:
        in_flight["ids"] = [r.request_id for r in stub.StreamRate(paced(30), timeout=30)]
    except grpc.RpcError as e:
        in_flight["error"] = f"{e.code()} {e.details()}"


worker = threading.Thread(target=stream_in_flight)
worker.start()
time.sleep(0.4)
rl = stub.ReloadMaps(pb.ReloadMapsRequest(), timeout=30)
worker.join()
check("a stream in flight survives the reload", in_flight.get("ids") == list(range(30)), str(in_flight)[:200])
check("ReloadMaps", len(rl.maps) == 2 and stub.GetMapInfo(pb.GetMapInfoRequest(map_id=MAP), timeout=5).created_utc != created, "")
created = stub.GetMapInfo(pb.GetMapInfoRequest(map_id=MAP), timeout=5).created_utc
(tmp / "map.h5").write_bytes(b"not a map")
c, d = code(lambda: stub.ReloadMaps(pb.ReloadMapsRequest(), timeout=30))
check("ReloadMaps broken file", c == grpc.StatusCode.FAILED_PRECONDITION and "still serving the previous maps" in d
      and "not an HDF5 file" in d, f"{c} {d}")
check("still serving", stub.RateTargetPose(req, timeout=5).reason == pb.TARGET_FOUND, "")
time.sleep(1.1)
check("rebuild 3", build(tmp / "map3.h5", 3).returncode == 0, "")
shutil.copy(tmp / "map3.h5", tmp / "map.h5")
server.send_signal(signal.SIGHUP)
deadline = time.time() + 20
while time.time() < deadline and stub.GetMapInfo(pb.GetMapInfoRequest(map_id=MAP), timeout=5).created_utc == created:
    time.sleep(0.05)
check("SIGHUP reloads", stub.GetMapInfo(pb.GetMapInfoRequest(map_id=MAP), timeout=5).created_utc != created, "")
# A damaged file (a flipped byte in the root object header) before a SIGHUP: the child
# check refuses it, and the server keeps serving the maps it had (issue 22 item 3).
created = stub.GetMapInfo(pb.GetMapInfoRequest(map_id=MAP), timeout=5).created_utc
damaged = bytearray((tmp / "map3.h5").read_bytes())
damaged[65] ^= 0x02
(tmp / "map.h5").write_bytes(bytes(damaged))
server.send_signal(signal.SIGHUP)
time.sleep(3)
check("SIGHUP with a damaged file keeps serving", stub.RateTargetPose(req, timeout=5).reason == pb.TARGET_FOUND
      and stub.GetMapInfo(pb.GetMapInfoRequest(map_id=MAP), timeout=5).created_utc == created, "")
shutil.copy(tmp / "map3.h5", tmp / "map.h5")

ex = subprocess.run(["/usr/bin/python3", str(SOURCE / "server" / "clients" / "python" / "graspmap_client.py"), "--server",
                     address, "--stubs", str(tmp / "example_stubs")], capture_output=True, text=True, timeout=60)
check("python client example", ex.returncode == 0 and "TARGET_FOUND" in ex.stdout and "alias" in ex.stdout,
      ex.stdout[-300:] + ex.stderr[-300:])
ex = subprocess.run(["/usr/bin/python3", str(SOURCE / "server" / "clients" / "python" / "graspmap_client.py"), "--server",
                     address, "--stubs", str(tmp / "example_stubs"), "--scene", str(scene_file)], capture_output=True, text=True,
                    timeout=60)
check("python client with a scene", ex.returncode == 0 and "skipped for the scene" in ex.stdout, ex.stdout[-300:] + ex.stderr[-300:])

# Study 3 with the simulated operator: in process and through the server give the same
# trials (the same engine), and a seed fixes every trial.
sim = [EXE, "fixture-sim", "--map", str(tmp / "map.h5"), "--repetitions", "1", "--json"]
a = subprocess.run(sim, capture_output=True, text=True, timeout=120)
b = subprocess.run(sim + ["--server", address], capture_output=True, text=True, timeout=120)
c = subprocess.run(sim, capture_output=True, text=True, timeout=120)
ja, jb = (json.loads(x.stdout) if x.returncode == 0 else {} for x in (a, b))
check("fixture-sim runs", a.returncode == 0 and len(ja.get("trials", [])) == 18 and len(ja["summary"]) == 6
      and all(t["outcome"] in ("grasped", "timeout", "collision", "no graspable pose") for t in ja["trials"]),
      a.stdout[-300:] + a.stderr[-300:])
check("fixture-sim over gRPC = in process", b.returncode == 0 and jb.get("trials") == ja.get("trials"), b.stderr[-300:])
check("fixture-sim is seeded", c.stdout == a.stdout, "")
assisted = [t for t in ja.get("trials", []) if t["condition"] != "manual"]
check("fixture-sim assisted trials ask the server", all(t["rate_calls"] > 0 for t in assisted) and len(assisted) == 12, "")
# --speed sets the operator; a bad one is named.
d = subprocess.run(sim + ["--speed", "0.3"], capture_output=True, text=True, timeout=120)
jd = json.loads(d.stdout) if d.returncode == 0 else {}
check("fixture-sim --speed", d.returncode == 0 and jd.get("operator", {}).get("speed") == 0.3 and ja.get("operator", {}).get("speed") == 0.15
      and jd.get("calibration") is None and jd.get("trials") != ja.get("trials"), d.stderr[-300:])
e = subprocess.run(sim + ["--speed", "0"], capture_output=True, text=True, timeout=60)
check("fixture-sim bad --speed", e.returncode == 1 and "--speed = 0; need 0..2 m/s" in e.stderr, e.stderr[-300:])

server.send_signal(signal.SIGTERM)
out, err = server.communicate(timeout=20)
check("SIGTERM stops gracefully", server.returncode == 0 and "stopping" in out, f"rc {server.returncode}: {out[-200:]} {err[-200:]}")
check("the damaged file was refused by its check", "reload failed, still serving the previous maps" in err
      and "refused: its check" in err and "damaged HDF5 metadata" in err, err[-600:])

# Issue 43, finding 4: with --token-file every service needs the token: Ping answers
# UNAUTHENTICATED without it; health and reflection calls are cancelled as they arrive,
# so that 64 token-less reflection streams hold no thread (with --max-threads 8) and a
# call with the token still answers.
TOKEN = "0123456789abcdef-live-token"
(tmp / "token").write_text(TOKEN + "\n")
guarded = subprocess.Popen([EXE, "serve", "--map", str(tmp / "map.h5"), "--listen", "127.0.0.1:0", "--token-file",
                            str(tmp / "token"), "--max-threads", "8"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
gline = guarded.stdout.readline()
gaddress = gline.split("listening on ")[1].split(";")[0].strip() if "listening on " in gline else ""
gchannel = grpc.insecure_channel(gaddress)
gstub = rpc.GraspMapStub(gchannel)
auth = (("authorization", "Bearer " + TOKEN),)
st, msg = code(lambda: gstub.Ping(pb.PingRequest(), timeout=5))
check("Ping needs the token", st == grpc.StatusCode.UNAUTHENTICATED and "this server needs a token" in msg, f"{st} {msg}")
st_h, _ = code(lambda: hrpc.HealthStub(gchannel).Check(hpb.HealthCheckRequest(), timeout=5))
st_h_ok, _ = code(lambda: hrpc.HealthStub(gchannel).Check(hpb.HealthCheckRequest(), timeout=5, metadata=auth))
st_r, _ = code(lambda: list(rrpc.ServerReflectionStub(gchannel).ServerReflectionInfo(
    iter([rpb.ServerReflectionRequest(list_services="")]), timeout=5)))
check("health and reflection need the token", st_h == grpc.StatusCode.CANCELLED and st_h_ok == grpc.StatusCode.OK
      and st_r == grpc.StatusCode.CANCELLED, f"{st_h} {st_h_ok} {st_r}")


def idle_requests():
    time.sleep(30)  # a token-less client that keeps its stream open
    yield rpb.ServerReflectionRequest(list_services="")


streams = [rrpc.ServerReflectionStub(gchannel).ServerReflectionInfo(idle_requests(), timeout=20) for _ in range(64)]
time.sleep(1.0)
st_ok, _ = code(lambda: gstub.Ping(pb.PingRequest(), timeout=5, metadata=auth))
rated = code(lambda: gstub.RateTargetPose(graspmap_client.approach_request(pb, MAP), timeout=5, metadata=auth))
check("64 token-less reflection streams hold no thread", st_ok == grpc.StatusCode.OK and rated[0] == grpc.StatusCode.OK,
      f"{st_ok} {rated}")
for s_ in streams:
    s_.cancel()
guarded.send_signal(signal.SIGTERM)
guarded.communicate(timeout=20)

# Issue 43, finding 9: SIGTERM during start-up ends it, and the map check it waits for
# goes too (it was blocked for the whole start-up: a slow check kept the server alive up
# to --map-check-timeout). The check is caught and stopped so that start-up waits.
slow = tmp / "slow_start.h5"
shutil.copy(tmp / "map.h5", slow)
caught, ended, check_state = None, None, ""
for attempt in range(5):
    starting = subprocess.Popen([EXE, "serve", "--map", str(slow), "--listen", "127.0.0.1:0"], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 10 and caught is None and starting.poll() is None:
        found = subprocess.run(["pgrep", "-f", "--", f"--check-map {slow}"], capture_output=True, text=True).stdout.split()
        if found:
            try:
                os.kill(int(found[0]), signal.SIGSTOP)
                caught = int(found[0])
            except ProcessLookupError:  # it finished first: try again
                break
    t1 = time.time()
    starting.send_signal(signal.SIGTERM)
    try:
        starting.communicate(timeout=10)
        ended = time.time() - t1
    except subprocess.TimeoutExpired:
        starting.kill()
        starting.communicate()
    if caught is not None:
        time.sleep(0.5)
        stat = pathlib.Path(f"/proc/{caught}/stat")
        check_state = stat.read_text().split()[2] if stat.exists() else "gone"
        if check_state not in ("Z", "gone"):
            os.kill(caught, signal.SIGKILL)
        break
check("SIGTERM during start-up ends it and its map check", caught is not None and ended is not None and ended < 3.0
      and check_state in ("Z", "gone"), f"check {caught}, ended after {ended} s, check state {check_state}")

finish()
