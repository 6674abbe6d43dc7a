"""Mission speed: simulated seconds per CPU second of one 3-robot trial of 400 s, one core.

Rows (each with its speed target):

* ``prior``: the default mission config (the ``generative`` setting) with the ``prior``
  predictor (no learned model): the cost of the mission loop itself.  Target >= 250x.
* ``lama``: the same with an untrained ``make_predictor("lama")`` at its default config, K = 1
  (the LaMa-sized figure, whichever checkpoint ships).  Target >= 100x.
* ``default``: the ``generative`` setting with its default signal
  (:data:`genexplore.mission.config.DEFAULT_SIGNAL`) and the default predictor (the shipped
  checkpoint; an untrained model of the default family when none ships).  Target >= 40x.
* ``default, first trial``: the ``default`` trial as the first one of a fresh Python process
  (a child process that imports, loads the checkpoint and runs it with no warm-up): what the
  trial costs when the TorchScript trace, the first calls of every kernel and oneDNN's
  primitive set-up are still to be paid (the numba kernels come from their on-disk cache,
  which the warm rows have filled).  Only the trial's own CPU time counts, not the imports and
  the checkpoint load (those are in ``benchmarks/cold_start.py``).  Target >= 70x.
* ``floor``: ``genexplore explore`` on a generated 600 x 600 floor plan at 0.1 m (60 m x 60 m:
  rooms off corridors, a walled edge; :func:`floor_plan`) with the default predictor, set up
  as the command sets it up (starts in the largest free region, settings scaled to the
  resolution, the predictor run at its training resolution).  Target >= 10x.

The towns are the paper's map (100 m x 100 m, 0.5 m cells, town (0, 0)).  Figures are CPU
time of this process (``time.process_time``): the machine is shared, and wall time would count
other jobs; the wall figure is in the note.  Each trial runs once for 5 s first, so imports,
numba caches and the model's first call are not counted.  :func:`prepare` is what
``benchmarks/run.py --profile mission --setting NAME`` profiles.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

#: (row name, target) per setting
ROWS = {
    "prior": ("trial speed, prior predictor", 250.0),
    "lama": ("trial speed, untrained lama at its default config, K = 1", 100.0),
    "default": ("trial speed, default signal and predictor (generative setting)", 40.0),
    "floor": ("explore: 600 x 600 floor plan at 0.1 m, default predictor", 10.0),
}
FIRST_TRIAL = ("trial speed, default signal and predictor, first trial in a fresh process", 70.0)

_FIRST_CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import bench_mission
from genexplore.core.parallel import steady_heap
steady_heap()
trial = bench_mission.prepare("default")
res = trial(400.0)
print("RESULT " + json.dumps({k: v for k, v in res.items()}))
"""


def floor_plan(n: int = 600, seed: int = 0) -> np.ndarray:
    """A floor plan of ``n x n`` cells at 0.1 m (60 m x 60 m at 600): a 0.3 m wall all round,
    two 2.4 m corridors crossing in the middle, and in each of the four blocks between them a
    2.4 m side corridor (open onto the vertical cross corridor) with a row of rooms 4-8 m wide
    on either side, each with a 1.2 m door onto it; walls inside are 0.2 m.  Deterministic
    for a ``seed``."""
    from genexplore.world.grid import FREE, OCCUPIED

    rng = np.random.default_rng(seed)
    cells = np.full((n, n), FREE, dtype=np.uint8)
    wall, inner, corridor, door = 3, 2, 24, 12
    mid = n // 2
    lo, hi = mid - corridor // 2, mid + corridor // 2  # the cross corridors span lo..hi
    for r0, r1 in ((wall, lo), (hi, n - wall)):
        for c0, c1 in ((wall, lo), (hi, n - wall)):
            cells[r0:r0 + inner, c0:c1] = cells[r1 - inner:r1, c0:c1] = OCCUPIED
            cells[r0:r1, c0:c0 + inner] = cells[r0:r1, c1 - inner:c1] = OCCUPIED
            s0 = (r0 + r1) // 2 - corridor // 2
            s1 = s0 + corridor  # the side corridor spans s0..s1
            cells[s0 - inner:s0, c0:c1] = cells[s1:s1 + inner, c0:c1] = OCCUPIED
            side = c1 - inner if c1 == lo else c0  # the block's wall on the vertical cross corridor
            cells[s0:s1, side:side + inner] = FREE
            bounds = [c0 + inner]
            while bounds[-1] < c1 - inner - 80:
                c = bounds[-1] + int(rng.integers(40, 81))
                cells[r0:s0, c:c + inner] = cells[s1:r1, c:c + inner] = OCCUPIED
                bounds.append(c + inner)
            bounds.append(c1 - inner + inner)  # the last room ends at the block's wall
            for a, b in zip(bounds[:-1], bounds[1:]):
                room = b - a - inner
                for wr in (s0 - inner, s1):  # one door per room on each side of the corridor
                    d = a + int(rng.integers(2, max(room - door - 2, 3)))
                    cells[wr:wr + inner, d:d + door] = FREE
    cells[:wall] = cells[-wall:] = OCCUPIED
    cells[:, :wall] = cells[:, -wall:] = OCCUPIED
    return cells


def _default_model():
    from genexplore.predictors import DEFAULT_PREDICTOR, load_predictor, make_predictor

    try:
        return load_predictor("default"), "default checkpoint"
    except FileNotFoundError:
        return make_predictor(DEFAULT_PREDICTOR), f"untrained {DEFAULT_PREDICTOR} (no shipped checkpoint)"


def prepare(setting: str) -> Callable[[float], dict]:
    """A function ``trial(time_cap_s) -> {sim_s, wall_s, cpu_s, timing, label}`` for one setting."""
    import torch

    from genexplore.mission import MissionConfig, apply_setting, run_trial
    from genexplore.predictors import load_predictor, make_predictor
    from genexplore.world.town import town_from_seed

    torch.set_num_threads(1)
    starts_m = None
    if setting == "floor":
        from genexplore.mission.trial import choose_starts, scale_to_resolution
        from genexplore.predictors.resampled import ResampledPredictor
        from genexplore.world.grid import OccupancyGrid

        world = OccupancyGrid(floor_plan(), 0.1, (0.0, 0.0))
        model, label = _default_model()
        model = ResampledPredictor(model, world.resolution_m)
        # as `genexplore explore` sets it up (its frame period is 2.5 s)
        base = apply_setting(MissionConfig(start="region", frame_period_s=2.5), "generative")
        base = scale_to_resolution(base, world.resolution_m)
        starts_m = choose_starts(world, base, np.random.default_rng(0).spawn(4)[0])
        label = f"{label}, 600 x 600 cells at 0.1 m"
    else:
        world = town_from_seed((0, 0))
        base = apply_setting(MissionConfig(predictor="prior"), "generative")
        if setting == "prior":
            model, label = load_predictor("prior"), "prior"
        elif setting == "lama":
            torch.manual_seed(0)  # the untrained weights, so that every run times the same trial
            model, label = make_predictor("lama"), "untrained lama, K = 1"
        elif setting == "default":
            model, label = _default_model()
        else:
            raise SystemExit(f"unknown mission setting {setting!r}; allowed: {', '.join(ROWS)}")

    def trial(time_cap_s: float) -> dict:
        import dataclasses

        cfg = dataclasses.replace(base, time_cap_s=time_cap_s)
        t0, c0 = time.perf_counter(), time.process_time()
        log = run_trial(world, cfg, np.random.default_rng(0), predictor=model, starts_m=starts_m)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return {"sim_s": log.duration_s, "wall_s": wall, "cpu_s": cpu, "timing": log.meta["timing_s"],
                "label": label, "explored": float(log.series.iloc[-1]["explored"])}

    return trial


def first_trial() -> dict:
    """The ``default`` trial run first in a fresh process (:data:`_FIRST_CHILD`)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    done = subprocess.run([sys.executable, "-c", _FIRST_CHILD, str(Path(__file__).resolve().parent)],
                          capture_output=True, text=True, env=env, check=True)
    line = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def _row(name: str, target: float, res: dict) -> dict:
    import os

    parts = ", ".join(f"{k} {v:.2f}" for k, v in res["timing"].items() if k not in ("wall", "cpu") and v >= 0.005)
    return {
        "name": f"{name} (CPU)", "value": res["sim_s"] / res["cpu_s"], "unit": "x real time",
        "target": f">= {target:g}", "target_op": ">=", "target_value": target,
        "note": (f"{res['label']}; {res['sim_s']:.0f} s simulated, explored {res['explored']:.1%}; "
                 f"wall {res['sim_s'] / res['wall_s']:.0f}x; load {os.getloadavg()[0]:.2f}; "
                 f"CPU s by part: {parts}"),
    }


def run() -> list[dict]:
    rows: list[dict] = []
    for setting, (name, target) in ROWS.items():
        trial = prepare(setting)
        trial(5.0)  # imports, numba caches, the model's first call
        res = trial(400.0)
        rows.append(_row(name, target, res))
        if setting == "default":
            rows.append(_row(*FIRST_TRIAL, first_trial()))
    return rows
