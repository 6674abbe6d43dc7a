"""Mission speed: simulated seconds per wall-clock second of one 3-robot trial.

Targets: with the default predictor every 2.5 s and the default uncertainty signal and task set
of the ``generative`` setting at least 20x faster than real time,
with the prior predictor (no learned model) at least 100x, and the full reproduction
(4 settings x 20 trials of 400 s) in at most 30 minutes on this 2-core machine.  Each trial
runs on the paper's map (100 m x 100 m, 0.5 m cells) with the generative reward; the CPU time
of the process is reported beside the wall time because the machine is shared.  When no
default checkpoint ships yet, an untrained model of the default family stands in (the same
network, so the same inference cost).  An untrained ``make_predictor("lama")`` at its default
config is timed too, so the LaMa-sized figure does not depend on which checkpoint ships.  The
CPU figures are the ones to compare: the wall figures count other jobs on a shared machine.
"""

from __future__ import annotations

import time

import numpy as np


def _predictor(name: str):
    from genexplore.predictors import DEFAULT_PREDICTOR, load_predictor, make_predictor

    try:
        return load_predictor(name), name
    except FileNotFoundError:
        return make_predictor(DEFAULT_PREDICTOR), f"untrained {DEFAULT_PREDICTOR} (no shipped checkpoint)"


def _trial(predictor, time_cap_s: float, reward: str = "generative") -> dict:
    from genexplore.mission import MissionConfig, run_trial
    from genexplore.town import town_from_seed

    town = town_from_seed((0, 0))
    cfg = MissionConfig(predictor="prior", reward=reward, time_cap_s=time_cap_s)
    t0, c0 = time.perf_counter(), time.process_time()
    log = run_trial(town, cfg, np.random.default_rng(0), predictor=predictor)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"sim_s": log.duration_s, "wall_s": wall, "cpu_s": cpu, "timing": log.meta["timing_s"]}


def run() -> list[dict]:
    import torch

    from genexplore.predictors import load_predictor

    torch.set_num_threads(1)
    rows: list[dict] = []
    prior = load_predictor("prior")
    _trial(prior, 5.0)  # warm up numba caches and imports
    res = _trial(prior, 400.0)
    parts = ", ".join(f"{k} {v:.2f}" for k, v in res["timing"].items() if k not in ("wall", "cpu"))
    rows.append({"name": "trial speed, prior predictor (wall)", "value": res["sim_s"] / res["wall_s"],
                 "unit": "x real time", "target": ">= 100", "note": f"{res['sim_s']:.0f} s simulated"})
    rows.append({"name": "trial speed, prior predictor (CPU)", "value": res["sim_s"] / res["cpu_s"],
                 "unit": "x real time", "target": ">= 100", "note": f"CPU s by part: {parts}"})
    model, label = _predictor("default")
    _trial(model, 2.5)
    res = _trial(model, 400.0)
    parts = ", ".join(f"{k} {v:.2f}" for k, v in res["timing"].items() if k not in ("wall", "cpu"))
    rows.append({"name": "trial speed, default predictor (wall)", "value": res["sim_s"] / res["wall_s"],
                 "unit": "x real time", "target": ">= 20", "note": label})
    rows.append({"name": "trial speed, default predictor (CPU)", "value": res["sim_s"] / res["cpu_s"],
                 "unit": "x real time", "target": ">= 20", "note": f"CPU s by part: {parts}"})
    # the LaMa-sized figure: an untrained LaMa at its default config (the shipped
    # checkpoint, when there is one, may be trained at another size)
    from genexplore.predictors import make_predictor

    lama = make_predictor("lama")
    _trial(lama, 2.5)
    lama_res = _trial(lama, 400.0)
    parts = ", ".join(f"{k} {v:.2f}" for k, v in lama_res["timing"].items() if k not in ("wall", "cpu"))
    rows.append({"name": "trial speed, untrained lama at its default config (CPU)",
                 "value": lama_res["sim_s"] / lama_res["cpu_s"], "unit": "x real time", "target": ">= 20",
                 "note": f"CPU s by part: {parts}"})
    # make reproduce: 4 settings x 20 trials of 400 s on 2 worker processes, each as costly as
    # the one measured
    per_trial = 400.0 / res["sim_s"]
    rows.append({"name": "reproduction estimate, wall (4 settings x 20 trials, 2 workers)",
                 "value": 80 * res["wall_s"] * per_trial / 2 / 60, "unit": "min", "target": "<= 30",
                 "note": "from the default-predictor trial's wall time (inflated when the machine is shared)"})
    rows.append({"name": "reproduction estimate, CPU (3 rewards x 10 trials, 2 cores)",
                 "value": 30 * res["cpu_s"] * per_trial / 2 / 60, "unit": "min", "target": "<= 30",
                 "note": "from the default-predictor trial's CPU time (two free cores)"})
    return rows
