"""What scoring every uncertainty signal at the snapshots costs one default trial.

The default mission (`generative`, `lama`) on town seed 3 for 400 s, with the signals scored
at the coverage snapshots (what an experiment does for its uncertainty tables) and without
(what `explore` does unless `--score-signals`): CPU seconds and real-time factor of each, after
a short warm-up trial, and whether the trajectories are the same (they must be).

    OMP_NUM_THREADS=1 python benchmarks/score_cost.py
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np


def main() -> None:
    from genexplore.mission import SCORED_SIGNALS, MissionConfig, apply_setting, run_trial
    from genexplore.predictors import load_predictor
    from genexplore.world.town import town_from_seed

    town = town_from_seed(3)
    predictor = load_predictor("lama")
    base = apply_setting(MissionConfig(predictor="lama", scored_signals=SCORED_SIGNALS), "generative")
    runs = (("warm-up", dataclasses.replace(base, time_cap_s=20.0)), ("scored", base),
            ("not scored", dataclasses.replace(base, scored_signals=())), ("scored again", base))
    logs = {}
    for label, cfg in runs:
        t = time.process_time()
        log = run_trial(town, cfg, np.random.default_rng(0), predictor=predictor)
        cpu_s = time.process_time() - t
        sim_s = float(log.series.time_s.iloc[-1])
        logs[label] = log
        print(f"{label}: {cpu_s:.1f} s CPU for {sim_s:.0f} s simulated = {sim_s / cpu_s:.1f}x real time", flush=True)
    same = np.array_equal(logs["scored"].trajectory_m, logs["not scored"].trajectory_m)
    print(f"same trajectory with and without scoring: {same}")


if __name__ == "__main__":
    main()
