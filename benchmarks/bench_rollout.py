"""Data-generation speed on one core: bounce-walk rollouts on 200 x 200 towns.

Target: the data engine needs >= 50 snapshots/s on 2 cores, so one core must run a
9-snapshot training rollout (10 % .. 90 % coverage) well under 0.3 s.  Town generation is not
timed; the observable mask is computed once per map (as the data engine does) and is timed.
Times are CPU time of this process (``time.process_time``): the machine is shared, and
wall-clock time would count the time other jobs hold the core.
"""

from __future__ import annotations

import time

import numpy as np

from genexplore.datagen.robots import TEST_LEVELS, TRAIN_LEVELS, run_rollout
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid, observable_mask

N_MAPS = 12


def _towns(rng: np.random.Generator, n: int) -> list[OccupancyGrid]:
    try:
        from genexplore.world.town import TownConfig, generate_town

        return [generate_town(TownConfig(), rng).grid for _ in range(n)]
    except ImportError:  # the town generator is optional here: fall back to random blocks
        grids = []
        for _ in range(n):
            cells = np.full((200, 200), FREE, dtype=np.uint8)
            for _ in range(12):
                r, c = rng.integers(5, 180, size=2)
                cells[r : r + rng.integers(12, 28), c : c + rng.integers(12, 28)] = OCCUPIED
            grids.append(OccupancyGrid(cells, 0.5))
        return grids


def _measure(grids: list[OccupancyGrid], levels, seed: int) -> tuple[float, int, list[float]]:
    children = np.random.SeedSequence(seed).spawn(len(grids))
    n_snapshots = 0
    sim_times = []
    t0 = time.process_time()
    for grid, child in zip(grids, children):
        observable = observable_mask(grid)
        rollout = run_rollout(grid, levels, np.random.default_rng(child), observable=observable)
        n_snapshots += len(rollout.snapshots)
        sim_times.append(rollout.time_s)
    return time.process_time() - t0, n_snapshots, sim_times


def run() -> list[dict]:
    grids = _towns(np.random.default_rng(0), N_MAPS)
    run_rollout(grids[0], (0.1,), np.random.default_rng(0))  # compile / load from the numba cache
    wall, n_snap, sim = _measure(grids, TRAIN_LEVELS, 1)
    wall_test, n_snap_test, _ = _measure(grids, TEST_LEVELS, 2)
    return [
        {"name": "training rollouts (10..90 %)", "value": len(grids) / wall, "unit": "rollouts/s",
         "note": f"CPU time, one core, {len(grids)} towns, mean {wall / len(grids) * 1e3:.0f} ms per rollout"},
        {"name": "training snapshots", "value": n_snap / wall, "unit": "snapshots/s", "target": ">= 25 per core",
         "note": f"{n_snap} of {9 * len(grids)} levels reached"},
        {"name": "simulated time to 90 % coverage (median)", "value": float(np.median(sim)), "unit": "s",
         "note": f"IQR {np.percentile(sim, 25):.0f}-{np.percentile(sim, 75):.0f} s, 3 robots at 2 m/s"},
        {"name": "test snapshots (20/35/50/65/80 %)", "value": n_snap_test / wall_test, "unit": "snapshots/s",
         "note": f"{len(grids) / wall_test:.1f} rollouts/s"},
    ]
