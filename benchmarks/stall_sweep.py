"""The stall sweep: generated floor plans and towns x seeds x reward settings x team sizes.

For every trial it prints the explored fraction at the end, the stalls the mission's stall
detector saw (no new area and no task reached for ``--window-s`` while a frontier remained) and,
for ``generative``, the goals its task life cycle retired; at the end the longest stall per
world and setting.  ``tests/mission/test_stall_property.py``
runs a small slice of it in CI; this script is the longer sweep::

    python benchmarks/stall_sweep.py --seeds 4 --time-cap-s 120
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

SETTINGS = ("generative", "visible", "constant", "nearest-frontier", "coordinated-frontier")


def worlds(seed: int):
    """A small generated floor plan (0.1 m) and a small town (0.5 m) of ``seed``."""
    from genexplore.world.floorplan import FloorPlanConfig, floorplan_from_seed
    from genexplore.world.town import TownConfig, town_from_seed

    yield "plan", floorplan_from_seed(seed, FloorPlanConfig(width_m=(20.0, 25.0), height_m=(15.0, 20.0))).grid
    yield "town", town_from_seed((seed, 0), TownConfig(size_m=(40.0, 40.0), n_buildings=(3, 5)))


def trial(world, setting: str, n_robots: int, seed: int, time_cap_s: float, window_s: float):
    """One trial with the ``prior`` predictor; returns its log."""
    from genexplore.mission import MissionConfig, apply_setting, run_trial
    from genexplore.mission.trial import scale_to_resolution

    res = world.resolution_m if hasattr(world, "resolution_m") else world.grid.resolution_m
    cfg = MissionConfig(predictor="prior", start="region", n_robots=n_robots, time_cap_s=time_cap_s,
                        stall_window_s=window_s)
    return run_trial(world, scale_to_resolution(apply_setting(cfg, setting), res), np.random.default_rng(seed))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--robots", default="1,3,5")
    ap.add_argument("--settings", default=",".join(SETTINGS))
    ap.add_argument("--time-cap-s", type=float, default=90.0)
    ap.add_argument("--window-s", type=float, default=10.0)
    args = ap.parse_args(argv)
    t0 = time.process_time()
    longest: dict[tuple[str, str], float] = {}
    for seed, n, setting in itertools.product(range(args.seeds), map(int, args.robots.split(",")),
                                              args.settings.split(",")):
        for kind, world in worlds(seed):
            log = trial(world, setting, n, seed, args.time_cap_s, args.window_s)
            stalls = log.meta["stalls_s"]
            worst = max((b - a for a, b in stalls), default=0.0)
            longest[(kind, setting)] = max(longest.get((kind, setting), 0.0), worst)
            retired = log.meta.get("tasks_retired")  # the task life cycle (generative only)
            life = "" if retired is None else f", goals retired {retired['goal_timeout']}"
            print(f"{kind} seed {seed} robots {n} {setting}: explored {log.series['explored'].iloc[-1]:.3f} "
                  f"({log.meta['end_reason']}), stalls {stalls}{life}", flush=True)
    print("longest stall (s) per world and setting:")
    for (kind, setting), s in sorted(longest.items()):
        print(f"  {kind:5s} {setting:22s} {s:6.1f}")
    print(f"CPU {time.process_time() - t0:.0f} s")


if __name__ == "__main__":
    main()
