#!/usr/bin/env python3
"""End-to-end tests of the graspmap CLI: help, version, JSON output, errors and exit codes."""
import csv
import json
import os
import pathlib
import subprocess
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "support"))
from checks import check, finish  # noqa: E402

EXE = sys.argv[1]


def run(*args, env=None):
    return subprocess.run([EXE, *args], capture_output=True, text=True, env=env, timeout=300)



tmp = pathlib.Path(tempfile.mkdtemp(prefix="graspmap_cli_"))
env = dict(os.environ, GRASPMAP_CACHE_DIR=str(tmp / "cache"))

r = run("--version")
check("version", r.returncode == 0 and r.stdout.startswith("graspmap 0."), r.stdout + r.stderr)
for cmd in ([], ["hand"], ["hand", "info"], ["hand", "fk"], ["hand", "init"], ["hand", "check"], ["workspace"], ["object"], ["object", "info"], ["object", "sample"], ["quality"], ["icr"], ["plan"], ["build"], ["map"], ["map", "info"], ["map", "diff"], ["map", "pose"], ["map", "repack"], ["map", "check"], ["stats"], ["compare"], ["report"], ["merge"], ["serve"], ["query"], ["fixture-sim"], ["bench", "server"], ["verify"]):
    r = run(*cmd, "--help")
    check("help " + " ".join(cmd), r.returncode == 0 and "Usage" in r.stdout or "usage" in r.stdout.lower(), r.stderr)

r = run("hand", "info", "dlr_hit2_like", "--json")
j = json.loads(r.stdout)
check("hand info dof", j["dof"] == 15 and len(j["fingers"]) == 5 and j["fingers"][0]["tip_radius"] == 0.011, r.stdout[:200])
check("hand info limits", any(x["name"] == "index_dist" and x["mimic"]["joint"] == "index_med" for x in j["joints"]), "")

r = run("hand", "fk", "barrett_bh282", "--q", "0.5,0.2,1.0,1.0", "--json")
j = json.loads(r.stdout)
check("fk links", len(j["links"]["bh_finger_13_link"]) == 7, r.stdout[:200])
check("fk jacobian", len(j["fingers"]["f2"]["jacobian"]) == 3 and len(j["fingers"]["f2"]["jacobian"][0]) == 2, str(j["fingers"]["f2"]))

r = run("hand", "fk", "barrett_bh282", "--q", "0.5,0.2")
check("fk wrong count", r.returncode == 1 and "--q has 2 values; hand barrett_bh282 has 4" in r.stderr, r.stderr)
r = run("hand", "fk", "barrett_bh282", "--q", "0.5,x,1,1")
check("fk bad number", r.returncode == 1 and "item 1 (\"x\") is not a finite number" in r.stderr, r.stderr)
r = run("hand", "fk", "barrett_bh282", "--q", "9,0,0,0")
check("fk out of limits", r.returncode == 1 and "--q[0] = 9 for joint bh_j32_joint; need 0..2.44" in r.stderr, r.stderr)
r = run("hand", "info", "nohand")
check("unknown hand", r.returncode == 1 and "nohand: not a bundled hand" in r.stderr and r.stderr.count("\n") == 1, r.stderr)

r = run("workspace", "barrett_bh282", "--resolution", "0.004", "--json", env=env)
j = json.loads(r.stdout)
check("workspace built", r.returncode == 0 and j["cache"] == "built" and len(j["fingers"]) == 3 and j["fingers"][0]["reachable_voxels"] > 1000, r.stdout[:300])
r = run("workspace", "barrett_bh282", "--resolution", "0.004", "--json", env=env)
j2 = json.loads(r.stdout)
check("workspace cache hit", j2["cache"] == "hit" and j2["fingers"][0]["reachable_voxels"] == j["fingers"][0]["reachable_voxels"], r.stdout[:300])
pathlib.Path(j2["cache_file"]).write_bytes(b"garbage")
r = run("workspace", "barrett_bh282", "--resolution", "0.004", env=env)
check("workspace unreadable cache", r.returncode == 1 and j2["cache_file"] in r.stderr and "unreadable workspace cache" in r.stderr, r.stderr)
r = run("workspace", "barrett_bh282", "--resolution", "0.004", "--max-samples", "4096", "--refine-rounds", "0", "--json", env=env)
jc = json.loads(r.stdout) if r.returncode == 0 else {}
check("workspace cap without convergence warns on stderr",
      r.returncode == 0 and not jc["fingers"][0]["converged"] and "finger f1: not converged; the last round added" in r.stderr
      and "raise --max-samples" in r.stderr, r.stderr[:400])
r = run("workspace", "barrett_bh282", "--resolution", "0.004", "--max-samples", "4096", "--refine-rounds", "0", env=env)
check("plain workspace says per finger whether it converged", r.returncode == 0 and
      "NOT converged (the last round added" in r.stdout.splitlines()[1], r.stdout[:400])
r = run("workspace", "barrett_bh282", "--resolution", "0.004", "--max-samples", "4096", "--json", env=env)
jc = json.loads(r.stdout) if r.returncode == 0 else {}
check("workspace refinement converges after the cap",
      r.returncode == 0 and all(f["converged"] for f in jc["fingers"]) and jc["fingers"][0]["refine_rounds"] > 0
      and "not converged" not in r.stderr, r.stderr[:400])
r = run("workspace", "barrett_bh282", "--resolution", "0", env=env)
check("workspace bad resolution", r.returncode == 1 and "workspace resolution = 0" in r.stderr, r.stderr)

# Typos get a suggestion (issue 42), and keep CLI11's exit codes.
t1, t2, t3 = run("biuld"), run("stats", "--jsn", "x.h5"), run("zzzzzzzz")
check("a mistyped command or option is suggested", t1.returncode != 0 and 'unknown command "biuld"; did you mean "build"?' in t1.stderr
      and t2.returncode != 0 and "did you mean --json?" in t2.stderr and "did you mean" not in t3.stderr, t1.stderr + t2.stderr + t3.stderr)
r = run("object", "info", "cylinder", "--json")
j = json.loads(r.stdout)
check("object info", abs(j["bbox"]["size"][2] - 0.1245) < 1e-9 and j["watertight"] and j["point_count"] > 1000, r.stdout[:300])
check("object cylinder", abs(j["inscribed_cylinder"]["r_c"] - 0.025) < 1e-4, str(j["inscribed_cylinder"]))
# Issue 43, finding 11: a point shell that would not fit in memory is refused up front
# (here under a 2 GB address-space limit), not after minutes in bad_alloc.
import resource
big = subprocess.run([EXE, "object", "info", "cylinder", "--radius", "0.05", "--height", "0.1", "--spacing", "0.0001"],
                     capture_output=True, text=True, timeout=60,
                     preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30)))
check("a point shell too big for memory is refused before the work", big.returncode == 1
      and "point_spacing = 0.0001 m gives 2923457 points, which need about 8.8 GB; this process may use" in big.stderr
      and "choose a coarser spacing" in big.stderr, big.stderr[-400:])
r = run("object", "info", "cylinder", "--radius", "0.03", "--height", "0.1", "--mass", "0.5", "--json")
j = json.loads(r.stdout)
check("object flags", abs(j["bbox"]["size"][0] - 0.06) < 1e-9 and j["mass"] == 0.5, r.stdout[:300])
r = run("object", "info", "box", "--radius", "0.1")
check("object flag mismatch", r.returncode == 1 and "--radius does not apply to object box" in r.stderr, r.stderr)
r = run("object", "info", "ycb:006_mustard_bottle", "--json")
j = json.loads(r.stdout)
check("ycb", abs(j["mass"] - 0.603) < 1e-12 and abs(j["volume"] * 1e6 - 612.0) < 0.1, r.stdout[:300])

out = tmp / "pts.json"
r = run("object", "sample", "sphere", "--spacing", "0.004", "--out", str(out), "--json")
pts = json.loads(out.read_text())
check("sample json", r.returncode == 0 and len(pts["points"]) > 100 and len(pts["points"][0]["s"]) == 3, r.stderr)
nb_ok = all(i in pts["points"][j]["neighbors"] for i, p in enumerate(pts["points"]) for j in p["neighbors"])
check("sample neighbours symmetric", nb_ok, "")
ply = tmp / "pts.ply"
r = run("object", "sample", "cylinder", "--out", str(ply))
lines = ply.read_text().splitlines()
check("sample ply", r.returncode == 0 and lines[0] == "ply" and any(l.startswith("element vertex") for l in lines), r.stderr)
r = run("object", "sample", "cylinder", "--out", str(tmp / "pts.xyz"))
check("sample bad ext", r.returncode == 1 and "need a .ply or .json file" in r.stderr, r.stderr)

bad = tmp / "open.obj"
bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\n")
r = run("object", "info", str(bad))
check("open mesh", r.returncode == 1 and str(bad) in r.stderr and "open mesh" in r.stderr, r.stderr)
empty = tmp / "empty.stl"
empty.write_text("solid e\nendsolid e\n")
r = run("object", "info", str(empty))
check("empty mesh", r.returncode == 1 and str(empty) in r.stderr, r.stderr)

# graspmap quality: three fingers at 120 degrees in a plane push down friction: t = 3 mu.
grasp = {"mu": 0.5, "cone_edges": 6, "torque_reference": "origin", "direction": [0, 0, -1, 0, 0, 0], "contacts": [
    {"p": [0.05, 0, 0], "n": [-1, 0, 0], "jacobian": [[0, 0.02, 0.03], [0.05, 0, 0.01], [0, -0.04, 0]], "tau_max": [1, 1, 1]},
    {"p": [-0.025, 0.0433013, 0], "n": [0.5, -0.8660254, 0], "jacobian": [[0.01, 0.02, 0.03], [0.05, 0, 0.01], [0, -0.04, 0.02]], "tau_max": [1, 1, 1]},
    {"p": [-0.025, -0.0433013, 0], "n": [0.5, 0.8660254, 0], "jacobian": [[0.02, 0.02, 0.0], [0.05, 0.01, 0.01], [0, -0.04, 0.03]], "tau_max": [1, 1, 1]}]}
qf = tmp / "grasp.json"
qf.write_text(json.dumps(grasp))
r = run("quality", "--contacts", str(qf), "--json")
j = json.loads(r.stdout) if r.returncode == 0 else {}
md = j.get("max_disturbance", {})
check("quality fc", r.returncode == 0 and j["force_closure"] and j["epsilon"] > 0 and j["facets"] > 10, r.stdout[:300] + r.stderr)
check("quality unit normal analytic", r.returncode == 0 and abs(md["unit_normal_forces"] - 1.5) < 1e-6, str(md))
check("quality torque limited <= exact", r.returncode == 0 and 0 < md["torque_limited"] <= md["torque_limited_exact"] * (1 + 1e-6), str(md))
fsum = [sum(f[k] for f in j.get("forces", [[0, 0, 0]])) for k in range(3)]
check("quality forces balance", r.returncode == 0 and abs(fsum[2] - md["torque_limited"]) < 1e-6 and abs(fsum[0]) < 1e-6, str(fsum))
nodir = json.loads(json.dumps(grasp))
del nodir["direction"]
for c in nodir["contacts"]:
    c.pop("jacobian"), c.pop("tau_max")
qf.write_text(json.dumps(nodir))
r = run("quality", "--contacts", str(qf), "--json")
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("quality nulls", r.returncode == 0 and j["forces"] is None and j["max_disturbance"]["unit_normal_forces"] is None
      and j["max_disturbance"]["torque_limited"] is None, r.stdout[:300] + r.stderr)
r = run("quality", "--contacts", str(qf))
check("quality text", r.returncode == 0 and "force closure; epsilon" in r.stdout, r.stdout + r.stderr)


def quality_error(name, text, expected):
    qf.write_text(text)
    r = run("quality", "--contacts", str(qf))
    check(name, r.returncode == 1 and expected in r.stderr and str(qf) in r.stderr and r.stderr.count("\n") == 1, r.stderr)


quality_error("quality bad json", '{"contacts": [', "not valid JSON")
bad = json.loads(json.dumps(grasp))
bad["contacts"][1]["n"] = [0, 0, 2]
quality_error("quality non-unit normal", json.dumps(bad), "contacts[1].n = [0,0,2] has norm 2; need a unit vector")
bad["contacts"][1]["n"] = [0, 0, 0]
quality_error("quality zero normal", json.dumps(bad), "contacts[1].n = [0,0,0] has norm 0; need a unit vector")
quality_error("quality nan", json.dumps(grasp).replace("0.05,", "NaN,", 1), "not valid JSON")
quality_error("quality inf", json.dumps(grasp).replace("0.05,", "1e999,", 1), "number overflow parsing '1e999'")
bad = json.loads(json.dumps(grasp))
bad["contacts"][2]["tau_max"] = [1, 1]
quality_error("quality jacobian size", json.dumps(bad), "contacts[2].tau_max has 2 entries but the jacobian has 3 columns")
bad = json.loads(json.dumps(grasp))
bad["contacts"][0]["jacobian"][1] = [1, 2]
quality_error("quality jacobian rows", json.dumps(bad), "contacts[0].jacobian[1] has 2 columns but row 0 has 3")
bad = json.loads(json.dumps(grasp))
bad["cone_edges"] = 2
quality_error("quality cone edges", json.dumps(bad), "cone_edges = 2 in " + str(qf) + "; need 3..64")
bad["cone_edges"] = 4294967302  # 2^32 + 6: once narrowed to 6 (issue 22, item 11)
quality_error("quality cone edges narrowing", json.dumps(bad), "cone_edges = 4294967302 in " + str(qf) + "; need 3..64")
bad["cone_edges"] = -2**63
quality_error("quality cone edges negative", json.dumps(bad), "cone_edges = -9223372036854775808 in " + str(qf) + "; need 3..64")
bad = json.loads(json.dumps(grasp))
bad["frobnicate"] = 1
quality_error("quality unknown field", json.dumps(bad), 'unknown field "frobnicate"')
# Hostile input (issue 22, item 4): nesting 100,000 deep overflowed the stack in the
# error message's dump; a huge value is echoed by its size, not whole.
quality_error("quality deep nesting", '{"contacts": ' + "[" * 100000 + "]" * 100000 + "}", "JSON nested deeper than 32 levels")
bad = json.loads(json.dumps(grasp))
bad["contacts"][0]["n"] = list(range(100000))
quality_error("quality huge value", json.dumps(bad), "contacts[0].n = [array of 100000 items]; need an array of 3 numbers")
bad["contacts"][0]["n"] = "x" * 1000
quality_error("quality long value", json.dumps(bad), 'contacts[0].n = "' + "x" * 76 + '...; need an array of 3 numbers')
r = run("quality", "--contacts", str(tmp / "missing.json"))
check("quality missing file", r.returncode == 1 and "missing.json: cannot open the contacts file" in r.stderr, r.stderr)

# graspmap icr on the thesis cylinder: a 4-finger prototype from the shell points.
r = run("object", "sample", "cylinder", "--out", str(tmp / "cyl.json"))
cyl = json.loads((tmp / "cyl.json").read_text())["points"]


def nearest(target):
    return min(range(len(cyl)), key=lambda i: sum((cyl[i]["p"][k] - target[k]) ** 2 for k in range(3)))


import math
proto = [nearest([0.025, 0, 0.02]), nearest([0.025 * math.cos(2.1), 0.025 * math.sin(2.1), -0.02]),
         nearest([0.025 * math.cos(4.2), 0.025 * math.sin(4.2), 0.0]), nearest([0.005, 0, 0.06225])]
contacts = ",".join(map(str, proto))
r = run("icr", "--object", "cylinder", "--contacts", contacts, "--mu", "0.5", "--cone-edges", "7", "--repeat", "5",
        "--inclusion", "thesis", "--json")
j = json.loads(r.stdout) if r.returncode == 0 else {}
# The default test (search-zone) keeps a subset of the thesis test's regions.
rz = run("icr", "--object", "cylinder", "--contacts", contacts, "--mu", "0.5", "--cone-edges", "7", "--json")
jz = json.loads(rz.stdout) if rz.returncode == 0 else {}
check("icr search-zone default", rz.returncode == 0 and jz["params"]["inclusion"] == "search-zone" and j and all(
    set(p["index"] for p in a["points"]) <= set(p["index"] for p in b["points"]) for a, b in zip(jz["regions"], j["regions"]))
      and sum(reg["size"] for reg in jz["regions"]) > len(proto), rz.stdout[:300] + rz.stderr)
# --points vertices takes the mesh file's vertex ids: a cube whose 8 corners are written
# twice (faces use the second copies), so the loaded mesh's order differs from the file's.
corners = [(x, y, z) for z in (0, 0.06) for y in (0, 0.06) for x in (0, 0.06)]
order = [5, 2, 7, 0, 3, 6, 1, 4]
obj_lines = [f"v {corners[c][0]} {corners[c][1]} {corners[c][2]}" for c in order] * 2
rec = {c: 8 + k for k, c in enumerate(order)}  # corner -> second-copy record (0-based)
faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
for a, b, c, d in faces:
    obj_lines += [f"f {rec[a] + 1} {rec[b] + 1} {rec[c] + 1}", f"f {rec[a] + 1} {rec[c] + 1} {rec[d] + 1}"]
cube_obj = tmp / "dup_cube.obj"
cube_obj.write_text("\n".join(obj_lines) + "\n")
ids = [order.index(0), 8 + order.index(3), order.index(5), order.index(6)]  # corners 0, 3, 5, 6 (a tetrahedron)
rv = run("icr", "--object", str(cube_obj), "--points", "vertices", "--contacts", ",".join(map(str, ids)), "--mu", "0.8",
         "--json")
jv = json.loads(rv.stdout) if rv.returncode == 0 else {}
want = [min(ids[0] % 8, ids[0]), ids[1] % 8, ids[2], ids[3]]  # a point reports its first file id
check("icr vertices in file order", rv.returncode == 0 and jv["points"]["ids"] == "file vertex order"
      and [reg["initial"] for reg in jv["regions"]] == want
      and all(abs(a - b) < 1e-6 for reg, i in zip(jv["regions"], ids) for a, b in zip(reg["points"][0]["p"], corners[order[i % 8]])),
      rv.stdout[:400] + rv.stderr)
# The same cube written in millimetres, read with --scale 0.001: file ids still resolve.
mm_cube = tmp / "dup_cube_mm.obj"
mm_cube.write_text("\n".join(l if not l.startswith("v ") else "v " + " ".join(f"{1000 * float(x):g}" for x in l.split()[1:])
                             for l in obj_lines) + "\n")
rm = run("icr", "--object", str(mm_cube), "--scale", "0.001", "--points", "vertices", "--contacts", ",".join(map(str, ids)),
         "--mu", "0.8", "--json")
jm = json.loads(rm.stdout) if rm.returncode == 0 else {}
check("icr vertices of a scaled mesh", rm.returncode == 0 and [reg["initial"] for reg in jm["regions"]] == want, rm.stdout[:300] + rm.stderr)
# An open mesh (the cube without its top face, issue 24): --points vertices needs no volume,
# so it runs; "com" is the area-weighted surface centroid, which for this cube is analytic
# (bottom 1 unit at z = 0, four sides at z = 3 cm: 0.12 / 5 = 2.4 cm up). --points shell
# needs a closed mesh and says so.
open_lines = [l for l in obj_lines if not l.startswith("f ")]
for a, b, c, d in faces[:1] + faces[2:]:
    open_lines += [f"f {rec[a] + 1} {rec[b] + 1} {rec[c] + 1}", f"f {rec[a] + 1} {rec[c] + 1} {rec[d] + 1}"]
open_obj = tmp / "open_cube.obj"
open_obj.write_text("\n".join(open_lines) + "\n")
ro = run("icr", "--object", str(open_obj), "--points", "vertices", "--contacts", ",".join(map(str, ids)), "--mu", "1.0", "--json")
jo = json.loads(ro.stdout) if ro.returncode == 0 else {}
check("icr vertices on an open mesh", ro.returncode == 0 and jo["force_closure"] and not jo["mesh"]["watertight"]
      and jo["points"]["ids"] == "file vertex order" and [reg["initial"] for reg in jo["regions"]] == want
      and jo["torque_reference_from"].startswith("the surface centroid")
      and all(abs(a - b) < 1e-9 for a, b in zip(jo["params"]["torque_reference"], [0.03, 0.03, 0.024])), ro.stdout[:400] + ro.stderr)
ro = run("icr", "--object", str(open_obj), "--points", "vertices", "--contacts", ",".join(map(str, ids)), "--mu", "1.0",
         "--com", "0.03,0.03,0.03", "--json")
check("icr on an open mesh takes --com", ro.returncode == 0 and json.loads(ro.stdout)["params"]["torque_reference"] == [0.03, 0.03, 0.03],
      ro.stdout[-300:] + ro.stderr)
ro = run("icr", "--object", str(open_obj), "--contacts", "0,1")
check("icr shell on an open mesh refused", ro.returncode == 1 and "open_cube.obj: open mesh: 1 holes larger than 10 % of the bbox diagonal"
      in ro.stderr and "only `icr --points vertices` takes an open one" in ro.stderr, ro.stderr)
rv = run("icr", "--object", str(cube_obj), "--points", "vertices", "--contacts", "0,1,2,16")
check("icr vertices out of range", rv.returncode == 1 and "--contacts item 3 = 16 is out of range 0..15 for the 16 vertices of" in rv.stderr,
      rv.stderr)
check("icr runs", r.returncode == 0 and j["force_closure"] and j["epsilon"] > 0 and abs(j["epsilon_min"] - 0.5 * j["epsilon"]) < 1e-15,
      r.stdout[:300] + r.stderr)
check("icr regions", r.returncode == 0 and [reg["points"][0]["index"] for reg in j["regions"]] == proto
      and all(reg["size"] == len(reg["points"]) > 3 for reg in j["regions"]), str([reg["size"] for reg in j.get("regions", [])]))
check("icr timings", r.returncode == 0 and j["repeat"] == 5 and all(
    j["timings_us"][k]["p10"] <= j["timings_us"][k]["median"] <= j["timings_us"][k]["p90"] for k in ("hull", "setup", "growth")), str(j.get("timings_us")))
# Same prototype through graspmap quality: the same epsilon.
q = {"mu": 0.5, "cone_edges": 7, "torque_reference": j["params"]["torque_reference"] if j else [0, 0, 0],
     "contacts": [{"p": reg["points"][0]["p"], "n": reg["points"][0]["n"], "s": reg["points"][0]["s"]} for reg in j.get("regions", [])]}
qf.write_text(json.dumps(q))
rq = run("quality", "--contacts", str(qf), "--json")
jq = json.loads(rq.stdout) if rq.returncode == 0 else {}
check("icr epsilon equals quality epsilon", rq.returncode == 0 and j and abs(jq["epsilon"] - j["epsilon"]) < 1e-9 * j["epsilon"],
      rq.stdout[:200] + rq.stderr)
r2 = run("icr", "--object", "cylinder", "--contacts", contacts, "--mu", "0.5", "--cone-edges", "7", "--growth", "all",
         "--inclusion", "thesis", "--json")
j2 = json.loads(r2.stdout) if r2.returncode == 0 else {}
check("icr growth all contains bfs", r2.returncode == 0 and all(
    set(p["index"] for p in a["points"]) <= set(p["index"] for p in b["points"]) for a, b in zip(j["regions"], j2["regions"])), r2.stderr)
r = run("icr", "--object", "cylinder", "--contacts", f"{proto[0]},{nearest([0.025, 0, 0.03])}")
check("icr not force closure", r.returncode == 1 and "is not force closure" in r.stderr and r.stderr.count("\n") == 1, r.stderr)
r = run("icr", "--object", "cylinder", "--contacts", f"{proto[0]},99999,{proto[2]}")
check("icr out of range", r.returncode == 1 and f"--contacts item 1 = 99999 is out of range 0..{len(cyl) - 1} for the {len(cyl)} shell points" in r.stderr, r.stderr)
r = run("icr", "--object", "cylinder", "--contacts", contacts, "--inclusion", "loose")
check("icr bad inclusion", r.returncode == 1 and "inclusion = loose in flags (--inclusion); need thesis, search-zone or strict" in r.stderr, r.stderr)
r = run("icr", "--object", "ycb:006_mustard_bottle", "--decimate", "5000", "--points", "vertices", "--contacts", "1878,328,1353,560",
        "--mu", "0.5", "--cone-edges", "7", "--json")
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("icr vertices", r.returncode == 0 and j["points"]["kind"] == "vertices" and 2400 < j["points"]["count"] < 2600, r.stdout[:300] + r.stderr)

# graspmap plan: the thesis cylinder between thumb and fingers (its centre 5 cm palmar and
# 19 cm out from the palm, its axis along the palm's y).
plan = ["plan", "--hand", "dlr_hit2_like", "--object", "cylinder", "--resolution", "0.002"]
ready = "-0.05 -0.19 0 0.70710678 -0.70710678 0 0"
r = run(*plan, "--pose", ready, "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("plan ok", r.returncode == 0 and j["status"] == "ok" and set(j["reachable"]) == {"thumb", "index", "middle", "ring", "little"},
      r.stdout[:300] + r.stderr)
if j.get("status") == "ok":
    check("plan five fingers", sorted(g["finger"] for g in j["goal"]) == ["index", "little", "middle", "ring", "thumb"], str(j["goal"])[:300])
    check("plan goal", len(j["goal"]) == len(j["regions"]) >= 2 and all(len(g["q"]) == 3 for g in j["goal"])
          and j["max_weight_N"]["torque_limited"] > 0 and j["epsilon_min"] == 0.5 * j["epsilon"], str(j)[:300])
    check("plan safe weight", 0 <= j["max_weight_N"]["safe"] <= j["max_weight_N"]["torque_limited"] * (1 + 1e-6)
          and j["friction_safety"] == 1.5 and j["liftable"] == (j["max_weight_N"]["safe"] >= j["object_weight_N"]), str(j["max_weight_N"]))
r = run(*plan, "--pose", ready, "--fingers", "thumb,index,middle", "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("plan --fingers", r.returncode == 0 and j["status"] == "ok" and sorted(g["finger"] for g in j["goal"]) == ["index", "middle", "thumb"]
      and j["reachable"]["ring"] > 0, r.stdout[:300] + r.stderr)
r = run(*plan, "--pose", ready, "--fingers", "thumb,pinky", env=env)
check("plan bad --fingers", r.returncode == 1 and 'hand dlr_hit2_like has no finger "pinky" (it has thumb, index, middle, ring, little)' in r.stderr, r.stderr)
r = run(*plan, "--pose", ready, "--optimal", "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {"max_weight_N": {"optimal": None}}
check("plan optimal", j["max_weight_N"]["optimal"] is not None and j["max_weight_N"]["optimal"] > 0 and len(j["optimal"]) == len(j["goal"]), str(j.get("max_weight_N")))
r = run(*plan, "--pose", ready, "--init", "closest", "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("plan closest", r.returncode == 0 and j["status"] in ("ok", "no_initial_fc", "goal_collision"), r.stdout[:200] + r.stderr)
r = run(*plan, "--pose", "-0.05 -0.19 0 1.41421356 -1.41421356 0 0", env=env)
check("plan refuses a quaternion of norm 2", r.returncode == 1 and "has norm 2; need a unit quaternion (within 0.001)" in r.stderr, r.stderr)
r = run(*plan, "--pose", ready, "--init", "nearest", env=env)
check("plan bad init", r.returncode == 1 and "--init = nearest; need random (Alg. 10) or closest (Alg. 3)" in r.stderr, r.stderr)
suggested = 0
for pose in ("-0.04 -0.17 0 0.70710678 -0.70710678 0 0", "-0.05 -0.15 0 0.70710678 -0.70710678 0 0", "-0.04 -0.19 0 0.70710678 -0.70710678 0 0"):
    r = run(*plan, "--pose", pose, "--json", env=env)
    j = json.loads(r.stdout) if r.returncode == 0 else {}
    if j.get("status") in ("no_initial_fc", "one_finger") and j.get("suggestion"):
        sg = j["suggestion"]
        check("plan suggestion", len(sg["points"]) == 5 and sg["thumb"] == "thumb" and len(sg["thumb_arrow"]["to"]) == 3, str(sg)[:200])
        suggested += 1
check("plan every failing pose has a suggestion", suggested == 3, f"{suggested} of 3")
# Two point contacts are never force closure, so no suggestion exists: plan says why (issue 24).
r = run(*plan, "--pose", "-0.04 -0.17 0 0.70710678 -0.70710678 0 0", "--fingers", "thumb,index", "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("plan no suggestion status", j.get("status") == "one_finger" and j.get("suggestion") is None
      and j.get("suggestion_status") == "no_force_closure", r.stdout[-300:] + r.stderr)
r = run(*plan, "--pose", "-0.04 -0.17 0 0.70710678 -0.70710678 0 0", "--fingers", "thumb,index", env=env)
check("plan says why no suggestion", r.returncode == 0 and "no suggestion: no force-closure grasp in" in r.stdout, r.stdout[-300:] + r.stderr)
r = run(*plan, "--pose", "1 0 0 1 0 0 0", "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("plan far", r.returncode == 0 and j["status"] == "no_reachable_points" and j["max_weight_N"]["torque_limited"] is None, r.stdout[:200] + r.stderr)
r = run(*plan, "--pose", "0 0 0 1 0 0 0", "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("plan collision", r.returncode == 0 and j["status"] == "collision", r.stdout[:200] + r.stderr)
r = run(*plan, "--pose", "0 0 0 1 0 0", env=env)
check("plan bad pose", r.returncode == 1 and "6 numbers; need 7 (x y z qw qx qy qz) or 16" in r.stderr, r.stderr)
r = run(*plan, "--pose", "2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1", "--json", env=env)
check("plan 4x4 pose", r.returncode == 1 and "not a rigid transform" in r.stderr, r.stderr)

# graspmap build (issue 5): a small job; a SIGKILLed run resumes to the same map; Ctrl-C
# stops cleanly with a resumable checkpoint; bad job files are named.
import signal
import time
jobdir = tmp / "jobs"
jobdir.mkdir()
(jobdir / "small.toml").write_text("""hand = "dlr_hit2_like"
object = "cylinder"
output = "small.h5"
[workspace]
resolution = 0.002
[map]
resolution = 0.03
k_z = 26
k_xy = 6
[run]
chunk_voxels = 100
""")
build = ["build", str(jobdir / "small.toml"), "--threads", "1"]
t0 = time.time()
r = run(*build, "-o", str(jobdir / "whole.h5"), "--json", env=env)
whole_seconds = time.time() - t0
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("build ok", r.returncode == 0 and j["stats"]["valid"] > 0 and j["chunks"] == 76 and j["chunks_resumed"] == 0
      and sum(j["stats"][k] for k in ("collision", "unreachable", "one_finger", "no_fc", "goal_collision", "valid")) == j["stats"]["potential"],
      r.stdout[:300] + r.stderr[-300:])
r = run("map", "info", str(jobdir / "whole.h5"), "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("map info", r.returncode == 0 and j["hand"] == "dlr_hit2_like" and j["grid"]["n"] == [19, 19, 21] and j["parameters"]["k_z"] == 26
      and len(j["hand_sha256"]) == 64 and j["schema_version"] == 8, r.stdout[:300] + r.stderr)


# Issue 24: a YCB-style scan (NAME/google_16k/textured.obj) is named after NAME; --name
# overrides; a mesh in millimetres is refused with its size and the --scale that reads it.
scan = tmp / "ycb" / "004_sugar_box" / "google_16k"
scan.mkdir(parents=True)
(scan / "textured.obj").write_text("".join(f"v {x} {y} {z}\n" for x in (0, 0.05) for y in (0, 0.05) for z in (0, 0.05)) +
    "f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n")
r = run("object", "info", str(scan / "textured.obj"), "--json", env=env)
check("scan named by its folder", r.returncode == 0 and json.loads(r.stdout)["name"] == "004_sugar_box", r.stdout[:200] + r.stderr)
r = run("object", "info", str(scan / "textured.obj"), "--name", "sugar", "--json", env=env)
check("object --name", r.returncode == 0 and json.loads(r.stdout)["name"] == "sugar", r.stdout[:200] + r.stderr)
(tmp / "mm.obj").write_text("".join(f"v {x} {y} {z}\n" for x in (0, 50) for y in (0, 50) for z in (0, 50)) +
    "f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n")
r = run("object", "info", str(tmp / "mm.obj"), env=env)
check("mesh in mm refused with its size", r.returncode == 1 and "bounding box is 50 x 50 x 50 m; meshes are read in metres" in r.stderr
      and "--scale 0.001" in r.stderr, r.stderr)
r = run("object", "info", str(tmp / "mm.obj"), "--scale", "0.001", "--json", env=env)
check("mesh in mm with --scale", r.returncode == 0 and abs(json.loads(r.stdout)["volume"] - 1.25e-4) < 1e-9, r.stdout[:300] + r.stderr)

# Stored goal contacts re-evaluated with graspmap quality are force closure.
fc = 0
valid = json.loads(run("stats", str(jobdir / "whole.h5"), "--json", env=env).stdout)["table_4_1"]["valid_fc_poses"]
rows = sorted(set(range(0, valid, max(1, valid // 8))))
for row in rows:
    cj = jobdir / f"pose{row}.json"
    r = run("map", "pose", str(jobdir / "whole.h5"), str(row), "--contacts-json", str(cj), "--json", env=env)
    q = run("quality", "--contacts", str(cj), "--json", env=env)
    fc += r.returncode == 0 and q.returncode == 0 and json.loads(q.stdout)["force_closure"]
check("stored goals are force closure (graspmap quality)", fc == len(rows) and len(rows) >= 5, f"{fc} of {len(rows)}")
# plan --map FILE --row R replays a stored pose (issue 42): the same epsilon and weights
# (the job's workspace resolution, which a map does not store, given as the job had it).
replayed = 0
for row in rows[:3]:
    stored = json.loads(run("map", "pose", str(jobdir / "whole.h5"), str(row), "--json", env=env).stdout)
    p = run("plan", "--map", str(jobdir / "whole.h5"), "--row", str(row), "--resolution", "0.002", "--json", env=env)
    pj = json.loads(p.stdout) if p.returncode == 0 else {}
    replayed += (pj.get("status") == "ok" and abs(pj["epsilon"] - stored["epsilon"]) <= 1e-6 * max(1.0, stored["epsilon"])
                 and abs(pj["max_weight_N"]["torque_limited"] - stored["max_weight_N"]) <= 1e-5 * max(1.0, stored["max_weight_N"]))
check("plan --map --row replays the stored grasp", replayed == 3, f"{replayed} of 3")
r = run("plan", "--row", "3", env=env)
check("plan --row without --map", r.returncode == 1 and "--row needs --map FILE" in r.stderr, r.stderr[-200:])
r = run("plan", "--map", str(jobdir / "whole.h5"), "--row", str(valid), env=env)
check("plan --map bad row", r.returncode == 1 and f"--row = {valid}; map " in r.stderr, r.stderr[-200:])
r = run("map", "pose", str(jobdir / "whole.h5"), str(valid), env=env)
check("map pose bad row", r.returncode == 1 and f"row = {valid}; " in r.stderr and f"holds poses 0..{valid - 1}" in r.stderr, r.stderr)
r = run("stats", str(jobdir / "whole.h5"), "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
t = j.get("table_4_1", {})
check("stats table 4.1", r.returncode == 0 and t["poses_per_voxel"] == 156 and t["voxels"] == 19 * 19 * 21
      and t["potential_poses"] == t["voxels"] * 156 and 0 < t["voxels_with_valid_poses"] <= t["valid_fc_poses"]
      and len(j["valid_per_direction"]) == 26 and sum(j["valid_per_direction"]) == t["valid_fc_poses"]
      and j["epsilon"]["count"] == t["valid_fc_poses"], r.stdout[:300] + r.stderr)


def start_and_stop(sig, min_chunks):
    """Starts the build and sends sig once min_chunks chunk files exist; returns the process."""
    proc = subprocess.Popen([EXE, *build], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ckpt = jobdir / "small.h5.checkpoint"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if ckpt.exists() and len(list(ckpt.rglob("chunk-*.bin"))) >= min_chunks:
            proc.send_signal(sig)
            break
        time.sleep(0.02)
    out, err = proc.communicate(timeout=120)
    return proc, out, err


proc, out, err = start_and_stop(signal.SIGKILL, 3)
check("build killed", proc.returncode == -signal.SIGKILL and not (jobdir / "small.h5").exists(), f"rc {proc.returncode}, {whole_seconds:.1f} s whole")
r = run(*build, "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("build resumed after SIGKILL", r.returncode == 0 and j.get("chunks_resumed", 0) >= 3, r.stdout[:300] + r.stderr[-300:])
r = run("map", "diff", str(jobdir / "small.h5"), str(jobdir / "whole.h5"), env=env)
check("resumed map is identical", r.returncode == 0 and "hold the same map" in r.stdout, r.stdout + r.stderr)
check("checkpoints removed", not (jobdir / "small.h5.checkpoint").exists(), "")
(jobdir / "small.h5").unlink()
proc, out, err = start_and_stop(signal.SIGINT, 2)
check("build Ctrl-C", proc.returncode == 130 and "Run the same command again to resume" in err
      and len(list((jobdir / "small.h5.checkpoint").rglob("chunk-*.bin"))) >= 2, f"rc {proc.returncode}: {err[-300:]}")
r = run(*build, "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("build resumed after Ctrl-C", r.returncode == 0 and j.get("chunks_resumed", 0) >= 2, r.stdout[:300] + r.stderr[-300:])
r = run("map", "diff", str(jobdir / "small.h5"), str(jobdir / "whole.h5"), env=env)
check("map after Ctrl-C is identical", r.returncode == 0, r.stdout + r.stderr)
# Issue 22 item 7: an absurd job is refused at once, naming the estimate; a signal before
# any chunk is computed (here during a workspace build into a fresh cache) ends the
# process at once.
(jobdir / "absurd.toml").write_text((jobdir / "small.toml").read_text().replace("resolution = 0.03", "resolution = 0.002")
                                    .replace("k_z = 26", "k_z = 182").replace("k_xy = 6", "k_xy = 360")
                                    .replace("chunk_voxels = 100", "chunk_voxels = 1").replace("small.h5", "absurd.h5"))
t0 = time.time()
r = run("build", str(jobdir / "absurd.toml"), "--quiet", env=env)
check("absurd job refused", r.returncode == 1 and "absurd.toml: " in r.stderr and " chunks of 1 voxels (" in r.stderr
      and "potential poses at resolution 0.002 m); need at most 1000000" in r.stderr and time.time() - t0 < 60
      and not (jobdir / "absurd.h5.checkpoint").exists(), r.stderr[-400:])
fresh_env = dict(env, GRASPMAP_CACHE_DIR=str(tmp / "fresh_cache"))
proc = subprocess.Popen([EXE, "build", str(jobdir / "small.toml"), "-o", str(jobdir / "early.h5")], env=fresh_env,
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
time.sleep(1.0)
t0 = time.time()
proc.send_signal(signal.SIGTERM)
out, err = proc.communicate(timeout=60)
check("SIGTERM before computing ends at once", proc.returncode == 130 and time.time() - t0 < 5
      and "interrupted before any chunk was computed" in err
      and "building the finger workspaces of dlr_hit2_like at 2 mm (not in the cache yet" in err,
      f"rc {proc.returncode} after {time.time() - t0:.1f} s: {err[-300:]}")
(jobdir / "other.toml").write_text((jobdir / "small.toml").read_text().replace("k_xy = 6", "k_xy = 4").replace("small.h5", "other.h5"))
r = run("build", str(jobdir / "other.toml"), "--quiet", env=env)
r = run("map", "diff", str(jobdir / "other.h5"), str(jobdir / "whole.h5"), env=env)
check("map diff differs", r.returncode == 1 and "k_xy: 4 vs 6" in r.stdout, r.stdout + r.stderr)
r = run("compare", str(jobdir / "whole.h5"), str(jobdir / "other.h5"), "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("compare", r.returncode == 0 and j["a"]["table_4_1"]["k_xy"] == 6 and j["b"]["table_4_1"]["k_xy"] == 4
      and len(j["directions"]) == 26, r.stdout[:300] + r.stderr)
r = run("compare", str(jobdir / "whole.h5"), str(jobdir / "other.h5"), env=env)
check("compare text", r.returncode == 0 and "approach directions" in r.stdout and "valid FC poses" in r.stdout, r.stdout[:500])
# No heading without lines under it (issue 24): a map compared with itself is better nowhere.
lines = r.stdout.splitlines()
check("compare headings have rows", all(lines[i + 1].startswith("    ") for i, l in enumerate(lines) if l.endswith("more valid poses:")),
      r.stdout[-500:])
r = run("compare", str(jobdir / "whole.h5"), str(jobdir / "whole.h5"), env=env)
check("compare with itself", r.returncode == 0 and r.stdout.count("has more valid poses in no approach direction") == 2, r.stdout[-500:])
# report: hands x objects. The matrix against stats --json, and the poses that hold the
# object's weight counted here from the exported CSV (safe_weight_N >= m g).
r = run("build", "--hand", "dlr2_like", "--object", "cylinder", "--resolution", "0.03", "--k-z", "26", "--k-xy", "6",
        "--workspace-resolution", "0.002", "-o", str(jobdir / "dlr2.h5"), "--quiet", env=env)
r = run("build", "--hand", "dlr_hit2_like", "--object", "sphere", "--resolution", "0.03", "--k-z", "26", "--k-xy", "6",
        "--workspace-resolution", "0.002", "-o", str(jobdir / "sphere.h5"), "--quiet", env=env)
maps3 = [str(jobdir / f) for f in ("whole.h5", "dlr2.h5", "sphere.h5")]
r = run("report", *maps3, "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}


def holding(m):
    run("export", m, "--csv", str(tmp / "hold.csv"), env=env)
    info_m = json.loads(run("map", "info", m, "--json", env=env).stdout)
    weight = info_m["parameters"]["object_mass"] * 9.81  # objects::kStandardGravity
    with open(tmp / "hold.csv") as fh:
        rows_h = list(csv.DictReader(fh))
    return sum(float(x["safe_weight_N"]) >= weight for x in rows_h), len(rows_h)


valid3 = [json.loads(run("stats", m, "--json", env=env).stdout)["table_4_1"]["valid_fc_poses"] for m in maps3]
hold3 = [holding(m) for m in maps3]
check("report matrix", r.returncode == 0 and j["hands"] == ["dlr_hit2_like", "dlr2_like"] and j["objects"] == ["cylinder", "sphere"]
      and j["matrix"]["valid"]["values"] == [[valid3[0], valid3[2]], [valid3[1], None]]
      and j["matrix"]["holding"]["values"] == [[hold3[0][0], hold3[2][0]], [hold3[1][0], None]]
      and all(h[1] == v for h, v in zip(hold3, valid3)), r.stdout[:600] + r.stderr)
check("report rankings and totals", r.returncode == 0 and set(j["rankings"]["cylinder"]) == {"dlr_hit2_like", "dlr2_like"}
      and j["rankings"]["sphere"] == ["dlr_hit2_like"]
      and [t["valid"] for t in j["hand_totals"]] == [valid3[0] + valid3[2], valid3[1]]
      and all(0 <= c["hold_share"] <= 1 and 0 < c["direction_share"] <= 1 for c in j["maps"]), r.stdout[-600:])
r = run("report", *maps3, env=env)
check("report text", r.returncode == 0 and "2 hands x 2 objects" in r.stdout and "per object, hands by valid poses that hold the weight"
      in r.stdout and f"{valid3[1]} (" in r.stdout, r.stdout + r.stderr)
r = run("report", maps3[0], str(jobdir / "other.h5"), env=env)
check("report refuses two maps of one pair", r.returncode == 1 and f"{maps3[0]} and {jobdir / 'other.h5'} are both maps of dlr_hit2_like on "
      "cylinder" in r.stderr, r.stderr)
r = run("report", maps3[1], str(jobdir / "other.h5"), "--json", env=env)
check("report notes other parameters", r.returncode == 0 and "built with different parameters" in r.stderr
      and any("r 0.03 m, 26 x 4 orientations" in n for n in json.loads(r.stdout)["notes"]), r.stderr)
r = run("report", maps3[0], str(tmp / "missing.h5"), env=env)
check("report names a missing map", r.returncode == 1 and "missing.h5" in r.stderr, r.stderr)
(jobdir / "bad.toml").write_text('hand = "dlr_hit2_like"\nobject = "cylinder"\n[grasp]\ncone_edges = 2\n')
r = run("build", str(jobdir / "bad.toml"), env=env)
check("build bad job", r.returncode == 1 and "cone_edges = 2 in bad.toml [grasp]; need 3..64" in r.stderr, r.stderr)
(jobdir / "typo.toml").write_text('hand = "dlr_hit2_like"\nobject = "cylinder"\n[map]\nkz = 62\n')
r = run("build", str(jobdir / "typo.toml"), env=env)
check("build unknown key", r.returncode == 1 and 'typo.toml: unknown key "kz" in [map]' in r.stderr, r.stderr)
r = run("build", str(jobdir / "bad.toml"), "--mu", "0.3", "--seed", "2", env=env)
check("build job with job flags refused", r.returncode == 1 and "bad.toml: --mu, --seed are the job file's to set" in r.stderr, r.stderr)
r = run("build", "--hand", "dlr_hit2_like", "--object", "cylinder", "--friction-safety", "0.5", "-o", str(jobdir / "x.h5"), env=env)
check("build bad friction safety", r.returncode == 1 and "friction_safety = 0.5 in flags; need 1..10" in r.stderr, r.stderr)
r = run("stats", str(jobdir / "whole.h5"), "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("stats safe weight", r.returncode == 0 and j["friction_safety"] == 1.5 and j["safe_weight_N"]["count"] == j["max_weight_N"]["count"] > 0
      and j["safe_weight_N"]["p50"] <= j["max_weight_N"]["p50"], r.stdout[-300:] + r.stderr)
# Export: the XDMF file parses, and every HDF5 dataset it names exists with the shape it
# says (h5ls); the PLY holds the voxels above the threshold; the CSV one row per pose.
import xml.etree.ElementTree as ET  # noqa: E402
exp = jobdir / "export"
exp.mkdir()
r = run("export", str(jobdir / "whole.h5"), "--xdmf", str(exp / "map.xmf"), "--ply", str(exp / "map.ply"), "--color", "count",
        "--min-share", "0.5", "--csv", str(exp / "map.csv"), env=env)
check("export runs", r.returncode == 0 and (exp / "map.export.h5").exists(), r.stderr)
items = ET.parse(exp / "map.xmf").getroot().findall(".//DataItem") if r.returncode == 0 else []
named = 0
for it in items:
    file, path = it.text.strip().rsplit(":", 1)
    ls = subprocess.run(["h5ls", f"{(exp / file).resolve()}/{path.lstrip('/')}"], capture_output=True, text=True)
    dims = it.get("Dimensions").split()
    shape = ls.stdout.split("{")[1].split("}")[0].replace("/Inf", "").split(", ") if ls.returncode == 0 and "{" in ls.stdout else []
    named += ls.returncode == 0 and shape == dims
# the voxel grid's 5 items and the poses' 6 (with safe_weight, schema 6)
check("xdmf names existing datasets", len(items) == 11 and named == len(items), f"{named} of {len(items)} ok")
info = json.loads(run("map", "info", str(jobdir / "whole.h5"), "--json", env=env).stdout)
with open(exp / "map.csv") as fcsv:
    rows = fcsv.read().splitlines()
check("csv one row per valid pose", len(rows) == 1 + info["stats"]["valid"] and rows[0].startswith("row,voxel,orientation,x,y,z")
      and ",max_weight_N,safe_weight_N," in rows[0], rows[0][:120])
ply = (exp / "map.ply").read_text().splitlines()
n_ply = int(next(l for l in ply if l.startswith("element vertex")).split()[2])
m = info["max_valid_per_voxel"]
check("ply holds the voxels above the threshold", 0 < n_ply <= info["voxels_with_valid_poses"] and
      all(float(l.split()[-1]) >= 0.5 * m for l in ply[ply.index("end_header") + 1:]) and len(ply) == ply.index("end_header") + 1 + n_ply, str(n_ply))
r = run("export", str(jobdir / "whole.h5"), "--ply", str(exp / "x.ply"), "--color", "beauty", env=env)
check("export bad color", r.returncode == 1 and "--color = beauty; need count, icr, epsilon or weight" in r.stderr, r.stderr)
(jobdir / "broken.h5").write_bytes((jobdir / "whole.h5").read_bytes()[:2000])
r = run("map", "info", str(jobdir / "broken.h5"), env=env)
check("map info broken file", r.returncode == 1 and "broken.h5" in r.stderr and "internal" not in r.stderr, r.stderr)
r = run("map", "check", str(jobdir / "whole.h5"), "--json", env=env)
j = json.loads(r.stdout) if r.returncode == 0 else {}
check("map check", j.get("ok") is True and j.get("schema_version") == 8 and j.get("content_digest_verified") is True, r.stdout + r.stderr)
r = run("map", "check", str(jobdir / "broken.h5"), env=env)
check("map check broken file", r.returncode == 1 and "broken.h5" in r.stderr and r.stdout == "", r.stderr)

# graspmap verify (issue 20): stored grasps in MuJoCo; a seeded sample is reproducible,
# bad input is named.
r = run("verify", str(jobdir / "whole.h5"), "--samples", "3", "--seed", "4", "--json", "--csv", str(exp / "verify.csv"), env=env)
v = json.loads(r.stdout) if r.returncode == 0 else {}
csv_rows = (exp / "verify.csv").read_text().splitlines() if r.returncode == 0 else []
check("verify json and csv", v.get("samples") == 3 and 0 <= v.get("held", -1) <= 3 and len(csv_rows) == 4 and
      csv_rows[0].startswith("row,voxel,orientation,predicted_N,liftable,outcome"), r.stdout[-300:] + r.stderr)
# The map's liftable promise is safe_weight (Alg. 6 at mu / 1.5), per CSV row.
lift_rows = [l.split(",") for l in csv_rows[1:]]
header = csv_rows[0].split(",") if csv_rows else []
safe_col = header.index("safe_weight_N") if "safe_weight_N" in header else -1
check("verify liftable is safe_weight >= weight", v.get("liftable_by") == "safe_weight" and v.get("friction_safety") == 1.5 and
      safe_col > 0 and "contact_search_m" in header and len(lift_rows) == 3 and
      all((float(c[safe_col]) >= v["object_weight_N"]) == (c[4] == "1") for c in lift_rows) and
      v.get("liftable") == sum(c[4] == "1" for c in lift_rows), str(csv_rows) + r.stderr)
# --pose-noise (issue 39, item 3): without error the trials repeat the exact run (the
# simulation is deterministic), with one they are seeded; a bad value is named.
rn = run("verify", str(jobdir / "whole.h5"), "--samples", "3", "--seed", "4", "--json", "--pose-noise", "0,0", "--trials", "2",
         "--csv", str(exp / "noise0.csv"), env=env)
vn = json.loads(rn.stdout) if rn.returncode == 0 else {}
n_lines = (exp / "noise0.csv").read_text().splitlines() if rn.returncode == 0 else [""]
n_rows = [dict(zip(n_lines[0].split(","), l.split(","))) for l in n_lines[1:]]
check("verify --pose-noise 0,0 repeats the exact run", rn.returncode == 0 and vn.get("pose_noise", {}).get("trials") == 2
      and len(n_rows) == 3 and all(int(c["noise_held"]) == (2 if c["outcome"] == "held" else 0) for c in n_rows),
      rn.stdout[-300:] + rn.stderr[-300:])
ra = run("verify", str(jobdir / "whole.h5"), "--samples", "3", "--seed", "4", "--json", "--pose-noise", "0.005,5", "--trials", "2", env=env)
rb = run("verify", str(jobdir / "whole.h5"), "--samples", "3", "--seed", "4", "--json", "--pose-noise", "0.005,5", "--trials", "2", env=env)
check("verify --pose-noise is seeded", ra.returncode == 0 and rb.returncode == 0
      and json.loads(ra.stdout)["pose_noise"] == json.loads(rb.stdout)["pose_noise"], ra.stderr[-300:])
rc_ = run("verify", str(jobdir / "whole.h5"), "--samples", "3", "--pose-noise", "0.5,5", env=env)
check("verify bad --pose-noise", rc_.returncode == 1 and "--pose-noise = 0.5,5; need TRANS,ROT with 0 <= TRANS <= 0.05 m" in rc_.stderr,
      rc_.stderr[-300:])
r2 = run("verify", str(jobdir / "whole.h5"), "--samples", "3", "--seed", "4", "--json", env=env)
check("verify is deterministic", r2.returncode == 0 and json.loads(r2.stdout)["held"] == v.get("held") and
      json.loads(r2.stdout)["load_ratio"] == v.get("load_ratio"), r2.stderr)
# The model it simulates, written out; the primitive cylinder collides as its exact shape.
r = run("verify", str(jobdir / "whole.h5"), "--samples", "1", "--json", "--mjcf", str(exp / "model.xml"), env=env)
xml = (exp / "model.xml").read_text() if (exp / "model.xml").exists() else ""
shape = json.loads(r.stdout).get("collision_shape") if r.returncode == 0 else None
check("verify writes its MJCF", r.returncode == 0 and xml.startswith("<mujoco model=") and "</mujoco>" in xml and
      shape == "cylinder" and v.get("collision_shape") == "cylinder" and '<geom class="object" type="cylinder"' in xml,
      str(shape) + r.stderr + xml[-300:])
r = run("verify", str(jobdir / "whole.h5"), "--samples", "1", "--json", "--no-joint-limits", "--mjcf", str(exp / "free.xml"), env=env)
free = (exp / "free.xml").read_text() if (exp / "free.xml").exists() else ""
check("verify --no-joint-limits", r.returncode == 0 and json.loads(r.stdout).get("joint_limits") is False and v.get("joint_limits") is True and
      ' range="' in xml and ' range="' not in free and "forcerange=" in free and
      any("--no-joint-limits" in n for n in json.loads(r.stdout).get("notes", [])), r.stdout[-300:] + r.stderr)
r = run("verify", str(jobdir / "whole.h5"), "--samples", "1", "--mu", "-1", env=env)
check("verify bad mu", r.returncode == 1 and "--mu = -1; need 0..10 (or leave it out for the map's 0.5)" in r.stderr, r.stderr)
r = run("verify", str(jobdir / "whole.h5"), "--samples", "1", "--mu", "0.75", "--json", env=env)
check("verify at another mu", r.returncode == 0 and json.loads(r.stdout)["simulated_mu"] == 0.75 and json.loads(r.stdout)["map_mu"] == 0.5,
      r.stdout[:300] + r.stderr)
r = run("verify", str(jobdir / "whole.h5"), "--samples", "0", env=env)
check("verify bad samples", r.returncode == 1 and "--samples = 0; need 1..1000000" in r.stderr, r.stderr)
r = run("verify", str(jobdir / "broken.h5"), env=env)
check("verify broken file", r.returncode == 1 and "broken.h5" in r.stderr and "internal" not in r.stderr, r.stderr)

# hand init / hand check (hands/README.md, "A new hand"): a sidecar from a URDF that loads,
# refuses to overwrite, and says what it chose; check names the contact geometry's fix.
hi = tmp / "hand_init"
hi.mkdir()
urdf = pathlib.Path(__file__).resolve().parents[2] / "hands/data/franka_hand_like/franka_hand_like.urdf"
r = run("hand", "init", str(urdf), "-o", str(hi / "gripper.toml"), "--json", env=env)
out = json.loads(r.stdout) if r.returncode == 0 else {}
check("hand init gripper", r.returncode == 0 and out.get("palm_link") == "hand" and
      [f["method"] for f in out.get("fingers", [])] == ["close", "close"] and (hi / "gripper.toml").exists(), r.stdout[-400:] + r.stderr)
r = run("hand", "init", str(urdf), "-o", str(hi / "gripper.toml"), env=env)
check("hand init keeps an existing sidecar", r.returncode == 1 and "gripper.toml: exists; pass --force to replace it" in r.stderr, r.stderr)
r = run("hand", "info", str(hi / "gripper.toml"), "--json", env=env)
check("hand init's sidecar loads", r.returncode == 0 and len(json.loads(r.stdout)["fingers"]) == 2, r.stderr)
r = run("hand", "check", "dlr_hit2_like", "--json", env=env)
hc = json.loads(r.stdout) if r.returncode == 0 else {}
check("hand check", r.returncode == 0 and len(hc.get("fingers", [])) == 5 and
      all(abs(f["reach_beyond_mm"]) < 1e-6 and f["method"] == "icr" for f in hc["fingers"]), r.stdout[-300:] + r.stderr)
# A sphere inside its tip link: check says by how much, and the fix.
bad = (pathlib.Path(__file__).resolve().parents[2] / "hands/data/dlr_hit2_like/dlr_hit2_like.toml").read_text()
bad = bad.replace('urdf = "dlr_hit2_like.urdf"', 'urdf = "%s"' % (urdf.parent.parent / "dlr_hit2_like/dlr_hit2_like.urdf"))
bad = bad.replace("sphere_radius = 0.011", "sphere_radius = 0.008", 1)
(hi / "small.toml").write_text(bad)
r = run("hand", "check", str(hi / "small.toml"), env=env)
check("hand check names a sphere inside its link", r.returncode == 0 and
      "reaches 3.00 mm beyond the fingertip sphere on the pad (tolerance 0.50 mm)" in r.stderr and "sphere_radius = 0.01100" in r.stderr,
      r.stderr[-600:])
r = run("hand", "init", str(hi / "missing.urdf"), env=env)
check("hand init missing URDF", r.returncode == 1 and "missing.urdf: URDF file not found" in r.stderr, r.stderr)
# A map with no valid pose says why, in build, map info and stats.
r = run("build", "--hand", "dlr_hit2_like", "--object", "box:x=0.3,y=0.3,z=0.3", "--resolution", "0.05", "--k-z", "14",
        "--k-xy", "1", "-o", str(hi / "thin.h5"), "--quiet", env=env)
thin = "0 valid poses of 16492 evaluated (0.000 %); the most common rejection (63 % of them) is collision: the open hand intersects"
check("build warns about an empty map", r.returncode == 0 and thin in r.stderr, r.stderr[-400:])
r = run("map", "info", str(hi / "thin.h5"), "--json", env=env)
check("map info carries the warning", r.returncode == 0 and any(thin in w for w in json.loads(r.stdout)["warnings"]), r.stdout[-300:])
r = run("stats", str(hi / "thin.h5"), env=env)
check("stats warns", r.returncode == 0 and thin in r.stderr, r.stderr)
# Maps remember the hand and object files they were built from (schema 8): verify finds
# them there, and says so, naming --hand, when the hand file moved.
r = run("build", "--hand", str(hi / "gripper.toml"), "--object", "box:x=0.05,y=0.06,z=0.1", "--resolution", "0.03", "--k-z", "14",
        "--k-xy", "2", "-o", str(hi / "gripper.h5"), "--quiet", env=env)
info = json.loads(run("map", "info", str(hi / "gripper.h5"), "--json", env=env).stdout) if r.returncode == 0 else {}
check("map info names its hand file", info.get("hand_source") == str(hi / "gripper.toml") and
      info.get("object_source") == "box:x=0.05,y=0.06,z=0.1", str(info.get("hand_source")) + r.stderr)
(hi / "gripper.toml").rename(hi / "moved.toml")
r = run("verify", str(hi / "gripper.h5"), "--samples", "1", env=env)
check("verify names a moved hand file", r.returncode == 1 and
      "built with hand franka_hand_like from %s, which is not there now; pass --hand" % (hi / "gripper.toml") in r.stderr, r.stderr)
r = run("verify", str(hi / "gripper.h5"), "--samples", "1", "--hand", str(hi / "moved.toml"), "--json", env=env)
check("verify with --hand", r.returncode == 0 and json.loads(r.stdout).get("samples", 1) >= 1, r.stderr[-300:])

finish()
