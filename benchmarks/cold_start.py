"""Cold start of ``genexplore explore``: the time from process start to the end of the first
mission step, and what it is made of.

Usage (about a minute)::

    OMP_NUM_THREADS=1 python benchmarks/cold_start.py               # 200 x 200 town, seed 3
    OMP_NUM_THREADS=1 python benchmarks/cold_start.py --warm-runs 3 --json out.json
    python benchmarks/cold_start.py --readonly-check                # root only (see below)

Each run is a fresh process that runs the real CLI (``genexplore.cli.entry`` with
``explore --map TOWN --out DIR --no-progress`` and every other option at its default: the
``generative`` reward with the default predictor ``lama``), with a few methods wrapped to take
timestamps and to end the process once step 1 of the mission loop is done (so nothing is
written).  The child imports numba and torch first, to time them apart; the CLI would import
both anyway.  Marks, in seconds from just before the process was started:

* ``python``: the interpreter up (the child's first line);
* ``numba``, ``torch``: their imports done;
* ``setup``: the CLI up to the mission loop (its imports, the map, the config, the
  checkpoint load: ``load_predictor`` is timed apart as ``checkpoint_s``);
* ``first_sense``: the first lidar scans (numba kernels: compiled or loaded from the cache);
* ``first_replan``: the first prediction (with the TorchScript trace, ``trace_s``), tasks and
  allocation (more numba kernels);
* ``first_step``: step 1 (motion, scans, path checks) done.

Each mark is given as wall time and as the process's CPU time (``time.process_time``) then:
on a shared machine the CPU figures are the ones to compare.

Two numba cache states are compared, each with ``NUMBA_CACHE_DIR`` set to a folder of its own:
*cold* (an empty folder: every kernel is compiled) and *warm* (the same folder again: every
kernel is loaded); a last run, *default*, leaves ``NUMBA_CACHE_DIR`` unset (as a user's
``genexplore explore`` does).  Without ``NUMBA_CACHE_DIR`` numba keeps its cache in ``__pycache__`` beside
each source file when that folder is writable, else in the user's cache folder
(``~/.cache/numba``); ``--readonly-check`` shows what happens with a copy of the package that
its user cannot write to: as the user ``nobody`` (so it needs root and ``setpriv``), once with a
writable ``HOME`` and once without one.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

_CHILD = r"""
import json, os, sys, time
t0 = float(sys.argv[1]); marks = {"python": time.time() - t0}; cpu = {"python": time.process_time()}
import numba  # noqa
marks["numba"] = time.time() - t0; cpu["numba"] = time.process_time()
import torch  # noqa
marks["torch"] = time.time() - t0; cpu["torch"] = time.process_time()
extra = {"trace_s": 0.0, "checkpoint_s": 0.0}
_trace = torch.jit.trace
def trace(*a, **k):
    s = time.time(); out = _trace(*a, **k); extra["trace_s"] += time.time() - s; return out
torch.jit.trace = trace
import genexplore.predictors as gp
_load = gp.load_predictor
def load_predictor(*a, **k):
    s = time.time(); out = _load(*a, **k); extra["checkpoint_s"] += time.time() - s; return out
gp.load_predictor = load_predictor
from genexplore.mission.loop import Simulation
def once(name, mark):
    fn = getattr(Simulation, name)
    def wrapped(self, *a, **k):
        out = fn(self, *a, **k)
        if mark not in marks:
            marks[mark] = time.time() - t0; cpu[mark] = time.process_time()
            if mark == "first_step":
                print("COLDSTART " + json.dumps({"marks": marks, "cpu": cpu, **extra}), flush=True)
                os._exit(0)
        return out
    setattr(Simulation, name, wrapped)
_run = Simulation.run
def run(self, *a, **k):
    marks["setup"] = time.time() - t0; cpu["setup"] = time.process_time()
    return _run(self, *a, **k)
Simulation.run = run
once("sense", "first_sense")
once("_replan_cycle", "first_replan")
once("check_paths", "first_step")
from genexplore.cli import entry
sys.argv = ["genexplore", "explore", "--map", sys.argv[2], "--out", sys.argv[3], "--no-progress"]
entry()
"""


def make_town(folder: Path, seed: int = 3) -> Path:
    """A default town (100 m at 0.5 m: 200 x 200 cells) written as ``.npz``, as the CLI makes it."""
    path = folder / f"town{seed}.npz"
    if not path.exists():
        subprocess.run([sys.executable, "-m", "genexplore", "map", "generate", "--seed", str(seed),
                        "--out", str(path)], check=True, capture_output=True, env=_env())
    return path


def _env(**extra: str) -> dict:
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("OMP_NUM_THREADS", "1")
    env.update(extra)
    return env


def one_run(town: Path, cache_dir: Path | None, out_dir: Path) -> dict:
    """One fresh process to the end of step 1; its marks (s from the process start)."""
    extra = {} if cache_dir is None else {"NUMBA_CACHE_DIR": str(cache_dir)}
    env = _env(**extra)
    if cache_dir is None:
        env.pop("NUMBA_CACHE_DIR", None)
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-c", _CHILD, repr(t0), str(town), str(out_dir)],
                          capture_output=True, text=True, env=env, timeout=600)
    for line in proc.stdout.splitlines():
        if line.startswith("COLDSTART "):
            doc = json.loads(line.removeprefix("COLDSTART "))
            doc["load_avg"] = os.getloadavg()[0]
            return doc
    raise RuntimeError(f"the child did not reach step 1 (rc {proc.returncode}):\n{proc.stderr[-3000:]}")


def cache_files(folder: Path) -> int:
    return sum(1 for _ in folder.rglob("*.nbc"))


def readonly_check(work: Path) -> list[str]:
    """Import and run a lidar kernel from a copy of the package its user cannot write to."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        return ["read-only check skipped: needs root and setpriv (it runs as the user nobody)"]
    ro = work / "ro"
    shutil.copytree(ROOT / "src", ro / "src", ignore=shutil.ignore_patterns("__pycache__"))
    home = work / "home"
    home.mkdir()
    os.chmod(work, 0o755)
    os.chmod(home, 0o777)
    code = ("import numpy as np\n"
            "from genexplore.robot.lidar import Lidar, LidarConfig\n"
            "cells = np.ones((50, 50), np.uint8)\n"
            "Lidar(LidarConfig(), 0.5).scan(cells, 12.0, 12.0, np.zeros_like(cells))\n"
            "print('scan ok')\n")
    lines = []
    for label, home_dir in (("HOME writable", str(home)), ("no writable HOME", "/nonexistent")):
        env = {"PATH": "/usr/bin:/bin", "HOME": home_dir, "PYTHONPATH": str(ro / "src"), "OMP_NUM_THREADS": "1"}
        proc = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", sys.executable,
                               "-c", code], capture_output=True, text=True, env=env, cwd="/", timeout=600)
        if proc.returncode == 0:
            tail = proc.stdout.strip()
        else:
            tail = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        where = sorted({str(p.parent.relative_to(home)) for p in home.rglob("*.nbc")})[:1] if home_dir == str(home) \
            else []
        lines.append(f"{label}: rc {proc.returncode}: {tail}" + (f" (cache in ~/{where[0]})" if where else ""))
    return lines


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--warm-runs", type=int, default=2, help="runs with the warm cache (the minimum is kept)")
    ap.add_argument("--seed", type=int, default=3, help="town seed")
    ap.add_argument("--json", type=Path, default=None, help="also write the runs here")
    ap.add_argument("--readonly-check", action="store_true", help="only the read-only install check")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="genexplore-cold-") as tmp:
        work = Path(tmp)
        if args.readonly_check:
            print("\n".join(readonly_check(work)))
            return 0
        town = make_town(work, args.seed)
        cache = work / "numba-cache"
        cache.mkdir()
        runs = {"cold": [one_run(town, cache, work / "out")]}
        n_files = cache_files(cache)
        runs["warm"] = [one_run(town, cache, work / "out") for _ in range(args.warm_runs)]
        runs["default"] = [one_run(town, None, work / "out")]  # numba's own choice: __pycache__ here
    keys = ["python", "numba", "torch", "setup", "first_sense", "first_replan", "first_step"]
    print(f"200 x 200 town seed {args.seed}, genexplore explore defaults; {n_files} numba cache files after "
          "the cold run; each mark: wall s from the process start / CPU s of the process")
    print("| run | " + " | ".join(keys) + " | checkpoint_s | trace_s | load |")
    print("|" + " --- |" * (len(keys) + 4))
    for state, docs in runs.items():
        for i, d in enumerate(docs):
            m, c = d["marks"], d["cpu"]
            print(f"| {state} {i + 1} | " + " | ".join(f"{m[k]:.2f} / {c[k]:.2f}" for k in keys)
                  + f" | {d['checkpoint_s']:.2f} | {d['trace_s']:.2f} | {d['load_avg']:.1f} |")
    if args.json is not None:
        args.json.write_text(json.dumps(runs, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
