"""Exploration environment speed on one core: env steps per second, 3 robots on a 200 x 200 town.

Targets: at least 2,000 env steps/s without prediction (a learning agent takes millions of steps;
at that rate a million take under ten minutes), and at least 1,000 steps/s
with the ``prior`` predictor and 0.5 s steps (``prediction_period_s=0.5``: one motion step, up
to 3 scans and one prediction per env step).  The rows:

* ``steps/s no prediction (2.5 s step)``: the default env, ``predict=False``, random waypoints
  (an env step = 5 motion steps of 0.5 s, each followed by one 360-ray 10 m lidar scan per
  robot that moved: up to 15 scans);
* ``scan share``: the lidar's part of that step;
* ``steps/s no prediction (0.5 s step)``;
* ``steps/s prior prediction (0.5 s step)``: the 1,000 steps/s target;
* ``predictor share``: the part of that step spent in the predictor's ``predict``;
* ``steps/s prior prediction (2.5 s step)``: the default env.

Where the time goes (cProfile and per-part timers of the target row, town 0, random
waypoints; a shared machine at load ~8, so compare figures of one run): before the ``prior``
fast path, about 2.2 ms a step, of which the ``prior`` predictor's ``predict`` was ~1.4 ms
(65 %): encoding the 200 x 200 map to the 128-pixel model input (two float64 area-resize matrix
products, ~0.7 ms) and decoding (bilinear back to 200 x 200 and restoring the observed cells,
~0.4 ms), all to return "unknown is free, observed cells as observed".  The env's own work is
~0.7 ms: the info's predicted-map accuracy (``exploration_metrics``, ~0.2 ms), 3 lidar scans
(~0.1 ms), planning the 3 waypoints (the straight line when clear, ~0.07 ms), the 3 crops
(~0.07 ms), the signal update (~0.06 ms).  ``PriorPredictor.predict_many`` now returns that
closed form directly (the observed map's occupied cells, 0 elsewhere, no resampling;
bit-identical to the round trip, see ``predictors/prior.py``).  Measured on the 2-core shared
machine at load 3.4-4.0, base and fast path alternated, three runs each: the target row went
from 493 / 513 / 510 to 1,660 / 1,592 / 1,508 steps/s, the predictor share from 66 % to 4 %, and
the 2.5 s-step prior row from 410 / 404 / 387 to 726 / 809 / 798 steps/s (the rows without
prediction did not change: 1,017-1,182 and 4,051-4,617 steps/s in both).

Times are CPU time of this process (``time.process_time``; the machine is shared).  Episodes
are reset when they end; resets (town generation) are not counted.
"""

from __future__ import annotations

import time

N_STEPS = 1000


def _rate(env, n_steps: int, seed: int = 0) -> tuple[float, float, float]:
    """(env steps per CPU second, share of it in the lidar, share in the predictor's predict)."""
    import genexplore.robot.lidar as lidar_mod

    env.reset(seed=seed)
    for i, a in enumerate(env.possible_agents):
        env.action_space(a).seed(seed + i)
    for _ in range(5):  # warm up (numba dispatch, planner buffers)
        env.step({a: env.action_space(a).sample() for a in env.agents})
    scan_s, predict_s = [0.0], [0.0]
    kernel = lidar_mod.scan_kernel

    def timed(fn, acc):
        def call(*args, **kw):
            t0 = time.process_time()
            try:
                return fn(*args, **kw)
            finally:
                acc[0] += time.process_time() - t0
        return call

    predictor = env._predictor
    total, done = 0.0, 0
    lidar_mod.scan_kernel = timed(kernel, scan_s)
    if predictor is not None:
        predictor.predict = timed(predictor.predict, predict_s)  # this instance only
    try:
        while done < n_steps:
            if not env.agents:
                env.reset()
            actions = {a: env.action_space(a).sample() for a in env.agents}
            t0 = time.process_time()
            env.step(actions)
            total += time.process_time() - t0
            done += 1
    finally:
        lidar_mod.scan_kernel = kernel
        if predictor is not None:
            del predictor.predict
    return done / total, scan_s[0] / total, predict_s[0] / total


def run() -> list[dict]:
    from genexplore.interfaces.env import ExploreParallelEnv

    rows = []
    env = ExploreParallelEnv(predict=False, n_robots=3, town_seed=0)
    rate, scan_share, _ = _rate(env, N_STEPS)
    rows.append({"name": "steps/s no prediction (2.5 s step)", "value": rate, "unit": "steps/s",
                 "target": ">= 2000", "target_op": ">=", "target_value": 2000.0,
                 "note": "3 robots, 200x200, 15 scans/step"})
    rows.append({"name": "scan share, no prediction", "value": 100 * scan_share, "unit": "%",
                 "note": "of the step's CPU time in the lidar kernel"})
    env = ExploreParallelEnv(predict=False, n_robots=3, town_seed=0, prediction_period_s=0.5)
    rate, _, _ = _rate(env, N_STEPS)
    rows.append({"name": "steps/s no prediction (0.5 s step)", "value": rate, "unit": "steps/s",
                 "target": ">= 2000", "target_op": ">=", "target_value": 2000.0,
                 "note": "prediction_period_s=0.5: 3 scans/step"})
    env = ExploreParallelEnv(predictor="prior", n_robots=3, town_seed=0, prediction_period_s=0.5)
    rate, _, predict_share = _rate(env, N_STEPS)
    rows.append({"name": "steps/s prior prediction (0.5 s step)", "value": rate, "unit": "steps/s",
                 "target": ">= 1000", "target_op": ">=", "target_value": 1000.0,
                 "note": "3 robots, 200x200, prediction_period_s=0.5, predictive signal, accuracy in info"})
    rows.append({"name": "predictor share, prior (0.5 s step)", "value": 100 * predict_share, "unit": "%",
                 "note": "of the step's CPU time in the prior's predict"})
    env = ExploreParallelEnv(predictor="prior", n_robots=3, town_seed=0)
    rate, _, _ = _rate(env, N_STEPS // 3)
    rows.append({"name": "steps/s prior prediction (2.5 s step)", "value": rate, "unit": "steps/s",
                 "note": "predictive signal, accuracy in info"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(f"{row['name']}: {row['value']:.4g} {row['unit']}  "
              f"(target {row.get('target', '-')}; {row.get('note', '')})")
