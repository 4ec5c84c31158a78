#!/usr/bin/env python3
"""`import graspmap` (python/): every binding against the CLI's --json, a map's stored
grasp replayed by graspmap.plan, the in-process rating against a live server's, errors
with their messages, and the GIL released in long calls.

    PYTHONPATH=build/python GRASPMAP_EXE=build/cli/graspmap python3 tests/python/test_python.py

(ctest sets both.) Plain unittest: python3-pytest is not in Debian's base set.
"""
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import numpy as np

import graspmap

EXE = os.environ["GRASPMAP_EXE"]
SOURCE = pathlib.Path(__file__).resolve().parents[2]
TMP = pathlib.Path(tempfile.mkdtemp(prefix="graspmap_python_"))
ENV = dict(os.environ, GRASPMAP_CACHE_DIR=str(TMP / "cache"))
os.environ["GRASPMAP_CACHE_DIR"] = ENV["GRASPMAP_CACHE_DIR"]
MAP = TMP / "map.h5"
WORKSPACE_RESOLUTION = 0.002  # the map's, so that plan() replays its grasps
TOL = 1e-9  # values that pass through JSON and back unchanged
FLOAT32_TOL = 1e-6  # stored as float32


def cli(*args):
    r = subprocess.run([EXE, *map(str, args)], env=ENV, capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise AssertionError(f"graspmap {' '.join(map(str, args))}: {r.stderr}")
    return json.loads(r.stdout) if "--json" in args else r.stdout


def plain(x):
    """Arrays back to lists, for comparing with the CLI's JSON."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, list):
        return [plain(v) for v in x]
    return x


def without(d, *keys):
    return {k: v for k, v in d.items() if k not in keys}


def setUpModule():
    cli("build", "--hand", "dlr_hit2_like", "--object", "cylinder", "--resolution", "0.03", "--k-z", "26", "--k-xy", "6",
        "--workspace-resolution", WORKSPACE_RESOLUTION, "--seed", "1", "-o", MAP, "--quiet")


class MapTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.m = graspmap.load_map(MAP)

    def test_meta_is_map_info(self):
        info = cli("map", "info", MAP, "--json")
        self.assertEqual(plain(self.m.meta), info)

    def test_columns_are_read_only_views_with_the_stored_shapes(self):
        p, meta = self.m.poses, self.m.meta
        P, F, Q = self.m.num_poses, len(meta["fingers"]), len(meta["joints"])
        self.assertGreater(P, 0)
        self.assertEqual(P, meta["stats"]["valid"])
        self.assertEqual(p["q_goal"].shape, (P, Q))
        self.assertEqual(p["contact_p"].shape, (P, F, 3))
        self.assertEqual(p["region_size"].shape, (P, F))
        self.assertEqual(p["epsilon"].dtype, np.float32)
        self.assertIn("safe_weight", p)
        self.assertTrue(np.all(p["safe_weight"] <= p["max_weight"] + FLOAT32_TOL))
        # Views of the one loaded map, not copies: two reads share memory.
        self.assertTrue(np.shares_memory(p["epsilon"], self.m.poses["epsilon"]))
        self.assertFalse(p["epsilon"].flags.writeable)
        with self.assertRaises(ValueError):
            p["epsilon"][0] = 1.0
        n = self.m.grid["n"]
        self.assertEqual(self.m.voxels["valid_count"].shape, tuple(n))
        self.assertEqual(self.m.orientations.shape, (26 * 6, 4))
        # A view outlives the Map object that made it.
        eps = graspmap.load_map(MAP).poses["epsilon"]
        self.assertEqual(eps.shape, (P,))
        self.assertTrue(np.all(np.isfinite(eps)))

    def test_rows_in_voxel_is_the_csr_of_the_voxel_column(self):
        voxel = self.m.poses["voxel"]
        counts = self.m.voxels["valid_count"].reshape(-1)
        for v in np.unique(voxel)[:20]:
            rows = self.m.rows_in_voxel(int(v))
            self.assertTrue(np.all(voxel[rows.start:rows.stop] == v))
            self.assertEqual(len(rows), counts[v])
        self.assertEqual(sum(len(self.m.rows_in_voxel(v)) for v in range(len(counts))), self.m.num_poses)

    def test_pose_of_is_the_voxel_centre_and_orientation(self):
        for row in (0, self.m.num_poses // 2, self.m.num_poses - 1):
            X = self.m.pose_of(row)
            c = self.m.voxel_center(int(self.m.poses["voxel"][row]))
            np.testing.assert_allclose(X[:3, 3], c, atol=TOL)
            np.testing.assert_allclose(X[:3, :3].T @ X[:3, :3], np.eye(3), atol=FLOAT32_TOL)
            w, x, y, z = self.m.orientations[self.m.poses["orientation"][row]].astype(float)
            # The rotation's z column from the quaternion (R e_z).
            rz = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]) / (w * w + x * x + y * y + z * z)
            np.testing.assert_allclose(X[:3, 2], rz, atol=FLOAT32_TOL)
            pose = cli("map", "pose", MAP, row, "--json")
            np.testing.assert_allclose(X[:3, 3], pose["X_OP"]["p"], atol=FLOAT32_TOL)
            self.assertEqual(self.m.plan_seed(row), pose["plan_seed"])

    def test_bad_rows_voxels_and_files_are_named(self):
        with self.assertRaisesRegex(graspmap.Error, r"row = -1; the map has pose rows 0\.\.\d+"):
            self.m.pose_of(-1)
        with self.assertRaisesRegex(graspmap.Error, r"voxel = 99999999; the map has voxels 0\.\.\d+"):
            self.m.rows_in_voxel(99999999)
        # A missing file is FileNotFoundError naming it (issue 42), for Map(Path) too.
        with self.assertRaises(FileNotFoundError) as missing:
            graspmap.load_map(TMP / "nowhere.h5")
        self.assertEqual(missing.exception.filename, str(TMP / "nowhere.h5"))
        self.assertIn("map file not found", str(missing.exception))
        with self.assertRaises(FileNotFoundError):
            graspmap.Map(TMP / "nowhere.h5")
        np.testing.assert_array_equal(graspmap.Map(pathlib.Path(MAP)).poses["epsilon"], graspmap.load_map(str(MAP)).poses["epsilon"])
        self.assertTrue(issubclass(graspmap.Error, ValueError))
        self.assertIn("the message is the one the CLI prints", graspmap.Error.__doc__)
        bad = TMP / "bad.h5"
        bad.write_bytes(b"not an HDF5 file at all")
        with self.assertRaisesRegex(graspmap.Error, "bad.h5"):
            graspmap.load_map(bad)


class HandObjectTest(unittest.TestCase):
    def test_hand_info_and_fk_are_the_clis(self):
        hand = graspmap.Hand("dlr_hit2_like")
        self.assertEqual(hand.dof, 15)
        self.assertEqual(plain(hand.info()), cli("hand", "info", "dlr_hit2_like", "--json"))
        q = [0.1] * 15
        self.assertEqual(plain(hand.fk(q)), cli("hand", "fk", "dlr_hit2_like", "--q", ",".join(["0.1"] * 15), "--json"))
        np.testing.assert_allclose(hand.fk()["q"], hand.info()["q_open"], atol=TOL)
        # Fingers in the hand's order, as Hand.fingers and the map's columns (issue 42).
        shadow = graspmap.Hand("shadow_hand_right")
        self.assertEqual(list(shadow.fk()["fingers"]), [f["name"] for f in shadow.info()["fingers"]])
        self.assertEqual(list(shadow.fk()["fingers"])[0], "thumb")

    def test_hand_errors_name_the_value(self):
        with self.assertRaisesRegex(graspmap.Error, "q has 2 values; hand dlr_hit2_like has 15 independent joints"):
            graspmap.Hand("dlr_hit2_like").fk([0.0, 0.0])
        with self.assertRaisesRegex(graspmap.Error, "no_such_hand"):
            graspmap.Hand("no_such_hand")

    def test_object_info_and_sample(self):
        obj = graspmap.Object("box", size=[0.05, 0.06, 0.1], mass=0.3)
        info = obj.info()
        self.assertAlmostEqual(info["mass"], 0.3, delta=TOL)
        self.assertEqual(plain(info), cli("object", "info", "box", "--size", "0.05,0.06,0.1", "--mass", "0.3", "--json"))
        s = obj.sample()
        self.assertEqual(s["p"].shape, (info["point_count"], 3))
        np.testing.assert_allclose(np.linalg.norm(s["n"], axis=1), 1.0, atol=1e-9)
        # Inward normals on a box centred at its CM: n . p < 0.
        self.assertTrue(np.all(np.sum(s["n"] * s["p"], axis=1) < 0))
        self.assertEqual(len(s["neighbor_begin"]), info["point_count"] + 1)
        v = obj.sample("vertices")
        self.assertEqual(v["p"].shape, (8, 3))

    def test_object_errors_name_the_option(self):
        with self.assertRaisesRegex(graspmap.Error, "radius does not apply to object box"):
            graspmap.Object("box", radius=0.1)
        with self.assertRaisesRegex(graspmap.Error, "size: need 3 numbers"):
            graspmap.Object("box", size=[0.1, 0.1])
        with self.assertRaisesRegex(graspmap.Error, "points = mesh; need shell or vertices"):
            graspmap.Object("sphere").sample("mesh")


class GraspTest(unittest.TestCase):
    def test_quality_antipodal_point_and_soft_contacts(self):
        # Analytic: two antipodal point contacts cannot resist a torque about the line
        # through them; soft contacts (torsional friction) can.
        contacts = [{"p": [0.03, 0, 0], "n": [-1, 0, 0]}, {"p": [-0.03, 0, 0], "n": [1, 0, 0]}]
        self.assertFalse(graspmap.quality(contacts, mu=0.5)["force_closure"])
        soft = graspmap.quality(np.array([[0.03, 0, 0, -1, 0, 0], [-0.03, 0, 0, 1, 0, 0]]), mu=0.5, contact_model="soft")
        self.assertTrue(soft["force_closure"])
        path = TMP / "contacts.json"
        path.write_text(json.dumps({"contacts": contacts, "mu": 0.5, "contact_model": "soft"}))
        self.assertEqual(plain(soft), cli("quality", "--contacts", path, "--json"))
        with self.assertRaisesRegex(graspmap.Error, r"quality\(\): contacts\[1\]\.n = \[2,0,0\] has norm 2; need a unit vector"):
            graspmap.quality([{"p": [0, 0, 0], "n": [1, 0, 0]}, {"p": [0, 0, 0], "n": [2, 0, 0]}])

    def test_icr_is_the_clis(self):
        obj = graspmap.Object("cylinder")
        p = obj.sample()["p"]
        # Three points 120 degrees apart around the side, and one on the top (as tests/cli).
        a = [0.0, 2.1, 4.2]
        targets = [[0.025 * np.cos(t), 0.025 * np.sin(t), z] for t, z in zip(a, [0.02, -0.02, 0.0])] + [[0.005, 0, 0.06225]]
        proto = [int(np.argmin(np.linalg.norm(p - t, axis=1))) for t in targets]
        out = graspmap.icr(obj, proto, mu=0.5, cone_edges=7)
        ref = cli("icr", "--object", "cylinder", "--contacts", ",".join(map(str, proto)), "--mu", "0.5", "--cone-edges", "7",
                  "--json")
        self.assertEqual(without(plain(out), "timings_us"), without(ref, "timings_us"))
        self.assertEqual(len(out["regions"]), 4)
        self.assertTrue(all(r["size"] >= 1 for r in out["regions"]))
        with self.assertRaisesRegex(graspmap.Error, "is not force closure"):
            graspmap.icr(obj, proto[:2], mu=0.1)

    def test_plan_replays_the_stored_grasp(self):
        m = graspmap.load_map(MAP)
        hand, obj = graspmap.Hand("dlr_hit2_like"), graspmap.Object("cylinder")
        par = m.meta["parameters"]
        for row in (0, m.num_poses // 3):
            p = graspmap.plan(hand, obj, m.pose_of(row), mu=par["mu"], cone_edges=par["cone_edges"], alpha=par["alpha"],
                              inclusion=par["inclusion"], friction_safety=par["friction_safety"], seed=m.plan_seed(row),
                              resolution=WORKSPACE_RESOLUTION)
            self.assertEqual(p["status"], "ok")
            self.assertAlmostEqual(p["epsilon"], float(m.poses["epsilon"][row]), delta=FLOAT32_TOL)
            self.assertAlmostEqual(p["max_weight_N"]["torque_limited"], float(m.poses["max_weight"][row]),
                                   delta=1e-5 * max(1.0, p["max_weight_N"]["torque_limited"]))
            self.assertAlmostEqual(p["max_weight_N"]["safe"], float(m.poses["safe_weight"][row]),
                                   delta=1e-5 * max(1.0, p["max_weight_N"]["safe"]))

    def test_plan_is_the_clis(self):
        pose = "0 0.12 0 0.7071067811865476 -0.7071067811865476 0 0"
        ref = cli("plan", "--hand", "dlr_hit2_like", "--object", "cylinder", "--pose", pose, "--json")
        out = graspmap.plan(graspmap.Hand("dlr_hit2_like"), graspmap.Object("cylinder"), [float(x) for x in pose.split()])
        self.assertEqual(without(plain(out), "timing_ms", "load_ms"), without(ref, "timing_ms", "load_ms"))

    def test_plan_errors_name_the_argument(self):
        hand, obj = graspmap.Hand("dlr_hit2_like"), graspmap.Object("cylinder")
        with self.assertRaisesRegex(graspmap.Error, "X_OP = .*: the quaternion .* has norm 2; need a unit quaternion"):
            graspmap.plan(hand, obj, [0, 0.1, 0, 2, 0, 0, 0])
        with self.assertRaisesRegex(graspmap.Error, "X_OP: need a 4x4 matrix or 7 numbers"):
            graspmap.plan(hand, obj, [0, 0.1, 0])
        with self.assertRaisesRegex(graspmap.Error, 'fingers = thumb,pinky: hand dlr_hit2_like has no finger "pinky"'):
            graspmap.plan(hand, obj, np.eye(4), fingers=["thumb", "pinky"])
        with self.assertRaisesRegex(graspmap.Error, "friction_safety = 0.5 in plan\\(\\); need 1..10"):
            graspmap.plan(hand, obj, np.eye(4), friction_safety=0.5)

    def test_closing_map_columns_and_replay(self):
        # A parallel gripper closes until contact (pipeline/README.md, "Closing fingers"):
        # the schema-7 columns are there with their shapes, and plan() at a row's pose
        # replays its grasp (closing is deterministic: no seed).
        out = TMP / "gripper.h5"
        cli("build", "--hand", "franka_hand_like", "--object", "box:x=0.05,y=0.06,z=0.1", "--resolution", "0.03",
            "--k-z", "26", "--k-xy", "6", "-o", out, "--quiet")
        m = graspmap.load_map(out)
        p, P = m.poses, m.num_poses
        self.assertGreater(P, 0)
        self.assertEqual(p["preshape"].shape, (P,))
        self.assertEqual(p["contact_link"].shape, (P, 2))
        self.assertEqual(p["patch_p"].shape, (P, 2, 3, 3))
        self.assertEqual(p["patch_link"].shape, (P, 2, 3))
        self.assertEqual(p["palm_offset"].shape, (P, 3))
        self.assertTrue(np.all(p["contact_link"] >= 0))  # both jaws in every grasp
        hand, obj = graspmap.Hand("franka_hand_like"), graspmap.Object("box:x=0.05,y=0.06,z=0.1")
        self.assertEqual([f["method"] for f in hand.info()["fingers"]], ["close", "close"])
        par = m.meta["parameters"]
        for row in (0, P // 2):
            r = graspmap.plan(hand, obj, m.pose_of(row), mu=par["mu"], cone_edges=par["cone_edges"], alpha=par["alpha"],
                              friction_safety=par["friction_safety"], preshape=int(p["preshape"][row]))
            self.assertEqual(r["status"], "ok")
            self.assertAlmostEqual(r["epsilon"], float(p["epsilon"][row]), delta=FLOAT32_TOL)
            self.assertAlmostEqual(r["max_weight_N"]["safe"], float(p["safe_weight"][row]),
                                   delta=1e-5 * max(1.0, r["max_weight_N"]["safe"]))
        with self.assertRaisesRegex(graspmap.Error, "preshape = 5: hand franka_hand_like has preshapes 0..0"):
            graspmap.plan(hand, obj, m.pose_of(0), preshape=5)
        with self.assertRaisesRegex(graspmap.Error, "preshape = wide: hand franka_hand_like has the preshapes open"):
            graspmap.plan(hand, obj, m.pose_of(0), preshape="wide")

    def test_plan_from_two_threads_at_two_resolutions(self):
        # Each call holds its own workspace: another thread's resolution replaces the
        # Hand's, never the one in use (it crashed: issue 43, finding 2).
        hand, obj = graspmap.Hand("dlr_hit2_like"), graspmap.Object("cylinder")
        pose = graspmap.load_map(MAP).pose_of(0)  # a grasp: the planner reads the workspace throughout
        ref = {res: plain(without(graspmap.plan(hand, obj, pose, resolution=res), "timing_ms", "load_ms")) for res in (0.004, 0.005)}
        errors, outs = [], []

        def worker(res):
            try:
                for _ in range(30):
                    outs.append((res, plain(without(graspmap.plan(hand, obj, pose, resolution=res), "timing_ms", "load_ms"))))
            except Exception as e:  # noqa: BLE001 - reported below
                errors.append(repr(e))
        threads = [threading.Thread(target=worker, args=(res,)) for res in (0.004, 0.005)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(errors, [])
        self.assertEqual(len(outs), 60)
        for res, out in outs:
            self.assertEqual(out, ref[res])

    def test_long_calls_release_the_gil(self):
        # While another thread is inside the C++ of a slow call, this thread runs.
        spins, done = 0, threading.Event()
        worker = threading.Thread(target=lambda: (graspmap.Object("ycb:006_mustard_bottle", spacing=0.002), done.set()))
        start = time.perf_counter()
        worker.start()
        while not done.is_set():
            spins += 1
        worker.join()
        seconds = time.perf_counter() - start
        self.assertGreater(seconds, 0.05, "the call was too quick to tell")
        # A held GIL would leave this loop a few 5 ms switch intervals at most.
        self.assertGreater(spins / seconds, 1e5, f"{spins} spins in {seconds:.3f} s")


class RateTest(unittest.TestCase):
    HAND = [0, 0.4, 0, 0.7071067811865476, -0.7071067811865476, 0, 0]

    def test_connect_to_nothing_names_the_address(self):
        with self.assertRaisesRegex(ConnectionError, r"no graspmap server answers at 127\.0\.0\.1:1 within 0\.5 s"):
            graspmap.connect("127.0.0.1:1", timeout=0.5)

    def test_rate_in_process_is_the_servers(self):
        server = subprocess.Popen([EXE, "serve", "--map", str(MAP), "--listen", "127.0.0.1:0"], env=ENV,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = server.stdout.readline()
            self.assertIn("listening on", line, server.stderr.read() if server.poll() is not None else line)
            address = line.split("listening on ")[1].split(";")[0].strip()
            pb, stub = graspmap.connect(address)
            from graspmap import client
            remote = stub.RateTargetPose(client.approach_request(pb, "dlr_hit2_like/cylinder"), timeout=10)
        finally:
            server.terminate()
            server.communicate(timeout=30)
        m = graspmap.load_map(MAP)
        local = graspmap.rate(m, self.HAND, [0, -0.1, 0], init_orientation=self.HAND[3:], candidates=3)
        self.assertEqual(local["reason"], "target_found")
        self.assertEqual(remote.reason, pb.TARGET_FOUND)
        t = local["target"]
        self.assertEqual((t["voxel"], t["orientation"]), (remote.grasp.voxel, remote.grasp.orientation))
        self.assertAlmostEqual(t["lambda"], getattr(remote, "lambda"), delta=1e-9)
        self.assertEqual(local["candidate_count"], remote.candidate_count)
        self.assertEqual([c["rank"] for c in local["candidates"]], [c.rank for c in remote.candidates])
        np.testing.assert_allclose(t["X_WT"]["p"], [remote.X_WT.p.x, remote.X_WT.p.y, remote.X_WT.p.z], atol=TOL)
        self.assertEqual(m.pose_of(t["row"])[:3, 3].tolist(), list(t["X_WT"]["p"]))

    def test_rate_with_a_scene_and_bad_requests(self):
        m = graspmap.load_map(MAP)
        floor = {"planes": [{"n_W": [0, 0, 1], "offset": -0.2}]}
        r = graspmap.rate(m, self.HAND, [0, -0.1, 0], scene=floor)
        self.assertIn(r["reason"], ("target_found", "no_valid_poses"))
        with self.assertRaisesRegex(graspmap.Error, "velocity: need 3 numbers"):
            graspmap.rate(m, self.HAND, [0, -0.1])
        with self.assertRaisesRegex(graspmap.Error, 'scene: unknown key "plane"'):
            graspmap.rate(m, self.HAND, [0, -0.1, 0], scene={"plane": []})
        with self.assertRaisesRegex(graspmap.Error, "candidates = -1; need >= 0"):
            graspmap.rate(m, self.HAND, [0, -0.1, 0], candidates=-1)


class ExampleTest(unittest.TestCase):
    def test_best_poses_example(self):
        r = subprocess.run([sys.executable, str(SOURCE / "examples" / "best_poses.py"), str(MAP), "--top", "5"],
                           env=dict(ENV, PYTHONPATH=os.pathsep.join(sys.path)), capture_output=True, text=True, timeout=300)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("the 5 that hold the most", r.stdout)
        self.assertIn(": ok", r.stdout)


if __name__ == "__main__":
    unittest.main(verbosity=1)
