"""Exploration environment speed on one core: env steps per second, 3 robots on a 200 x 200 town.

Target: at least 2,000 env steps/s without prediction (a learning agent takes millions of
steps; at that rate a million take under ten minutes).  One env step is one
prediction period (2.5 s of simulated time = 5 motion steps of 0.5 s, each followed by one
360-ray 10 m lidar scan per robot that moved), so an env step holds up to 15 scans; the lidar
alone (~0.1 ms a scan, ``bench_lidar``; 1.3-1.9 ms an env step measured) caps it near
500-700 steps/s, and the grid searches for waypoints behind known obstacles (~3 ms each, about
one step in two on a town) take as long again.  The target is out of reach without a faster
lidar or a shorter env step.  The rows:

* ``steps/s no prediction``: the default env, ``predict=False``, random waypoints;
* ``steps/s prior``: with the ``prior`` predictor and the ``predictive`` signal (the default);
* ``steps/s no prediction, 0.5 s step``: ``prediction_period_s=0.5`` (one motion step and up
  to 3 scans per env step), the configuration closest to the target's intent;
* ``scan share``: the lidar's part of the no-prediction step.

Times are CPU time of this process (``time.process_time``; the machine is shared).  Episodes
are reset when they end; resets (town generation) are not counted.
"""

from __future__ import annotations

import time

N_STEPS = 1000


def _rate(env, n_steps: int, seed: int = 0) -> tuple[float, float]:
    """(env steps per CPU second, share of it in the lidar)."""
    import genexplore.robot.lidar as lidar_mod

    env.reset(seed=seed)
    for i, a in enumerate(env.possible_agents):
        env.action_space(a).seed(seed + i)
    for _ in range(5):  # warm up (numba dispatch, planner buffers)
        env.step({a: env.action_space(a).sample() for a in env.agents})
    scan_s = [0.0]
    kernel = lidar_mod.scan_kernel

    def timed_kernel(*args):
        t0 = time.process_time()
        try:
            return kernel(*args)
        finally:
            scan_s[0] += time.process_time() - t0

    total, done = 0.0, 0
    lidar_mod.scan_kernel = timed_kernel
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
    return done / total, scan_s[0] / total


def run() -> list[dict]:
    from genexplore.interfaces.env import ExploreParallelEnv

    rows = []
    env = ExploreParallelEnv(predict=False, n_robots=3, town_seed=0)
    rate, scan_share = _rate(env, N_STEPS)
    rows.append({"name": "steps/s no prediction (2.5 s step)", "value": rate, "unit": "steps/s",
                 "target": ">= 2000", "note": "3 robots, 200x200, 15 scans/step"})
    rows.append({"name": "scan share, no prediction", "value": 100 * scan_share, "unit": "%",
                 "note": "of the step's CPU time in the lidar kernel"})
    env = ExploreParallelEnv(predict=False, n_robots=3, town_seed=0, prediction_period_s=0.5)
    rate, _ = _rate(env, N_STEPS)
    rows.append({"name": "steps/s no prediction (0.5 s step)", "value": rate, "unit": "steps/s",
                 "target": ">= 2000", "note": "prediction_period_s=0.5: 3 scans/step"})
    env = ExploreParallelEnv(predictor="prior", n_robots=3, town_seed=0)
    rate, _ = _rate(env, N_STEPS // 3)
    rows.append({"name": "steps/s prior prediction (2.5 s step)", "value": rate, "unit": "steps/s",
                 "note": "predictive signal, accuracy in info"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(f"{row['name']}: {row['value']:.4g} {row['unit']}  "
              f"(target {row.get('target', '-')}; {row.get('note', '')})")
