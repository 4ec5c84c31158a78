#!/usr/bin/env python3
"""Cluster builds end to end (issue 6): mpirun --mpi and --shard/merge give maps whose
/poses and /voxels are bitwise those of a single-process build (graspmap map diff and
h5diff); a rank killed mid-run fails the job with a clear message and a rerun resumes to
the same map; the Slurm templates run (a stand-in sbatch runs the scripts at once); job
lists build many pairs in one command."""
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "support"))
from checks import check, finish  # noqa: E402
import time

EXE = sys.argv[1]
SOURCE = pathlib.Path(sys.argv[2])
tmp = pathlib.Path(tempfile.mkdtemp(prefix="graspmap_cluster_"))
env = dict(os.environ, GRASPMAP_CACHE_DIR=str(tmp / "cache"), OMPI_ALLOW_RUN_AS_ROOT="1",
           OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMPI_MCA_rmaps_base_oversubscribe="1")
MPIRUN = ["mpirun", "--allow-run-as-root", "--oversubscribe"]


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, env=kw.pop("env", env), timeout=600, **kw)



def same(a, b):
    """graspmap map diff, and h5diff of the /poses and /voxels datasets."""
    d = run([EXE, "map", "diff", str(a), str(b)])
    h = [run(["h5diff", "-q", str(a), str(b), g, g]).returncode for g in ("/poses", "/voxels")]
    return d.returncode == 0 and h == [0, 0], d.stdout[-300:] + d.stderr[-300:] + f" h5diff {h}"


job = tmp / "small.toml"
job.write_text("""hand = "dlr_hit2_like"
object = "cylinder"
output = "small.h5"
[workspace]
resolution = 0.002
[map]
resolution = 0.03
k_z = 26
k_xy = 6
[run]
chunk_voxels = 150
""")
whole = tmp / "whole.h5"
r = run([EXE, "build", str(job), "-o", str(whole), "--threads", "1", "--json"])
check("single-process build", r.returncode == 0 and json.loads(r.stdout)["stats"]["valid"] > 0, r.stderr[-300:])
chunks = json.loads(r.stdout)["chunks"] if r.returncode == 0 else 0

for n in (2, 3):
    out = tmp / f"mpi{n}.h5"
    r = run(MPIRUN + ["-np", str(n), EXE, "build", str(job), "--mpi", "-o", str(out), "--threads", "1", "--json"])
    ok, detail = same(whole, out) if r.returncode == 0 else (False, "")
    check(f"mpirun -np {n} bitwise", r.returncode == 0 and ok, r.stderr[-500:] + detail)
    check(f"mpirun -np {n} one JSON result", r.returncode == 0 and r.stdout.count('"output"') == 1, r.stdout[-300:])

r = run(MPIRUN + ["-np", "2", EXE, "build", str(job), "-o", str(tmp / "x.h5")])
check("mpirun without --mpi refused", r.returncode != 0 and "running under mpirun with 2 ranks" in r.stderr
      and "add --mpi" in r.stderr and not (tmp / "x.h5").exists(), r.stderr[-400:])


def rank_pid(rank):
    """The pid of the graspmap process of this MPI rank (from its environment)."""
    for p in pathlib.Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            cmd = (p / "cmdline").read_bytes().split(b"\0")
            environ = (p / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if cmd and cmd[0].decode(errors="replace") == EXE and f"OMPI_COMM_WORLD_RANK={rank}".encode() in environ:
            return int(p.name)
    return None


# A rank dies (SIGKILL) once some chunks are saved: the job fails with rank 0's message,
# and the same command run again resumes to the same map.
killed = tmp / "killed.h5"
mpi_build = MPIRUN + ["-np", "2", EXE, "build", str(job), "--mpi", "-o", str(killed), "--threads", "1"]
proc = subprocess.Popen(mpi_build, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
ckpt = pathlib.Path(str(killed) + ".checkpoint")
deadline, victim = time.time() + 120, None
while time.time() < deadline and proc.poll() is None:
    if ckpt.exists() and len(list(ckpt.rglob("chunk-*.bin"))) >= 4:
        victim = rank_pid(1)
        if victim:
            os.kill(victim, signal.SIGKILL)
        break
    time.sleep(0.02)
out, err = proc.communicate(timeout=120)
saved = len(list(ckpt.rglob("chunk-*.bin")))
check("killed rank fails the job", victim is not None and proc.returncode != 0 and not killed.exists()
      and "stopped by a signal" in err and "Run the same command again to resume" in err and saved >= 4,
      f"victim {victim}, rc {proc.returncode}, {saved} chunks: {err[-600:]}")
r = run(mpi_build + ["--json"])
j = json.loads(r.stdout) if r.returncode == 0 else {}
ok, detail = same(whole, killed) if r.returncode == 0 else (False, "")
check("rerun resumes to the same map", r.returncode == 0 and j.get("chunks_resumed", 0) >= 4 and ok,
      r.stderr[-300:] + detail)

# Slurm templates, with a stand-in sbatch that runs each script (and each array task) now.
bin_dir = tmp / "bin"
bin_dir.mkdir()
(bin_dir / "sbatch").write_text("""#!/bin/bash
array=""
while [[ $# -gt 0 && $1 == --* ]]; do
  case $1 in --array=*) array=${1#--array=} ;; esac
  shift
done
script=$1; shift
if [[ -n $array ]]; then
  lo=${array%-*}; hi=${array#*-}
  for ((i = lo; i <= hi; i++)); do
    SLURM_ARRAY_TASK_ID=$i SLURM_ARRAY_TASK_MIN=$lo SLURM_ARRAY_TASK_MAX=$hi bash "$script" "$@" >&2 || exit 1
  done
else
  bash "$script" "$@" >&2 || exit 1
fi
echo "$RANDOM;cluster"
""")
(bin_dir / "sbatch").chmod(0o755)
senv = dict(env, PATH=f"{bin_dir}:{env['PATH']}", GRASPMAP=EXE, SLURM_CPUS_PER_TASK="1")
slurm = SOURCE / "jobs" / "slurm"
r = run(["bash", str(slurm / "submit_sharded.sh"), str(job), "3"], env=senv)
merged = tmp / "small.h5"
ok, detail = same(whole, merged) if r.returncode == 0 and merged.exists() else (False, "")
check("slurm array of 3 shards + merge bitwise", r.returncode == 0 and "merge: job" in r.stdout and ok,
      r.stdout[-300:] + r.stderr[-600:] + detail)
shards = sorted(tmp.glob("small.shard-*-of-3.h5"))
check("three shard files", len(shards) == 3, str(shards))
r = run([EXE, "merge", str(shards[0]), str(shards[2]), "-o", str(tmp / "x.h5")])
check("merge refuses a missing shard", r.returncode == 1 and "shard 1 of 3 missing" in r.stderr, r.stderr)
r = run([EXE, "stats", str(shards[0])])
check("a shard is not a whole map", r.returncode == 1 and "this is shard 0 of 3" in r.stderr, r.stderr)
r = run([EXE, "merge", *map(str, reversed(shards)), "-o", str(tmp / "merged2.h5"), "--json"])
ok, detail = same(whole, tmp / "merged2.h5") if r.returncode == 0 else (False, "")
check("merge in any order", r.returncode == 0 and json.loads(r.stdout)["shards"] == 3 and ok, r.stderr[-300:] + detail)
r = run(["bash", str(slurm / "mpi.sbatch"), str(job)], env=dict(senv, MPIRUN_ARGS="--oversubscribe -np 2"))
ok, detail = same(whole, merged) if r.returncode == 0 else (False, "")
check("slurm mpi template", r.returncode == 0 and ok, r.stderr[-500:] + detail)

# A job list: two pairs in one MPI run.
study = tmp / "study.toml"
study.write_text(job.read_text().replace('output = "small.h5"\n', "").replace('hand = "dlr_hit2_like"\n', "")
                 + '\n[[job]]\nhand = "dlr_hit2_like"\noutput = "list_a.h5"\n'
                 + '\n[[job]]\nhand = "dlr_hit2_like"\noutput = "list_b.h5"\n[job.map]\nseed = 2\n')
r = run(MPIRUN + ["-np", "2", EXE, "build", str(study), "--mpi", "--threads", "1", "--json"])
j = json.loads(r.stdout) if r.returncode == 0 else {}
ok, detail = same(whole, tmp / "list_a.h5") if r.returncode == 0 else (False, "")
d = run([EXE, "map", "diff", str(tmp / "list_a.h5"), str(tmp / "list_b.h5")])
check("job list under MPI", r.returncode == 0 and len(j.get("jobs", [])) == 2 and ok and d.returncode == 1
      and "seed: 1 vs 2" in d.stdout, r.stderr[-400:] + detail + d.stdout[-200:])
r = run([EXE, "build", str(study), "-o", str(tmp / "x.h5")])
check("job list with -o refused", r.returncode == 1 and "lists 2 jobs" in r.stderr, r.stderr)

finish()
