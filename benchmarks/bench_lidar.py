"""Lidar speed on one core: one 360-ray, 10 m scan on a 200 x 200 town, and visible-unknown counts.

Target: at most 0.1 ms per scan (every robot scans after every motion step, in the data
engine's rollouts and in a mission, so the scan sets the pace of both).
``count_visible_unknown`` is timed per query point on a half-explored map, as the
visible-entropy reward calls it.  Times are CPU time of this process (``time.process_time``):
the machine is shared, and wall-clock time would count the time other jobs hold the core.
"""

from __future__ import annotations

import time

import numpy as np

from genexplore.robot.lidar import Lidar, LidarConfig, count_visible_unknown, scan_kernel
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN


def _town_cells(rng: np.random.Generator) -> np.ndarray:
    try:
        from genexplore.world.town import TownConfig, generate_town

        return generate_town(TownConfig(), rng).grid.cells
    except ImportError:  # the town generator is optional here: fall back to random blocks
        cells = np.full((200, 200), FREE, dtype=np.uint8)
        for _ in range(12):
            r, c = rng.integers(0, 180, size=2)
            cells[r : r + rng.integers(12, 28), c : c + rng.integers(12, 28)] = OCCUPIED
        return cells


def _best_of(fn, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def run() -> list[dict]:
    rng = np.random.default_rng(0)
    truth = _town_cells(rng)
    lidar = Lidar(LidarConfig(range_m=10.0, n_rays=360), resolution_m=0.5)
    free_r, free_c = np.nonzero(truth == FREE)
    pick = rng.choice(free_r.size, size=2000)
    xs = (free_c[pick] + rng.random(pick.size)) * 0.5
    ys = (free_r[pick] + rng.random(pick.size)) * 0.5
    observed = np.zeros_like(truth)
    lidar.scan(truth, xs[0], ys[0], observed)  # compile / load from the numba cache

    def scans() -> None:
        obs = np.zeros_like(truth)
        for x, y in zip(xs, ys):
            lidar.scan(truth, x, y, obs)

    no_mask = np.zeros((1, 1), dtype=bool)
    no_blocks = np.zeros((1, 1), dtype=np.int64)
    rows_f = ys / 0.5
    cols_f = xs / 0.5

    def kernel_scans() -> None:
        obs = np.zeros_like(truth)
        for r, c in zip(rows_f, cols_f):
            scan_kernel(truth, r, c, lidar.range_cells, lidar.cos_a, lidar.sin_a, obs, no_mask, False, no_blocks, -1)

    per_scan_ms = _best_of(scans) / xs.size * 1e3
    per_kernel_ms = _best_of(kernel_scans) / xs.size * 1e3

    # a half-explored map for the reward query: truth visible where known, unknown elsewhere
    half = np.where(rng.random(truth.shape) < 0.5, truth, UNKNOWN).astype(np.uint8)
    count_visible_unknown(half, rows_f[:2], cols_f[:2], lidar.range_cells, 360)
    per_point_ms = _best_of(lambda: count_visible_unknown(half, rows_f, cols_f, lidar.range_cells, 360)) / xs.size * 1e3
    return [
        {"name": "scan 360 rays 10 m, 200x200 (Lidar.scan)", "value": per_scan_ms, "unit": "ms/scan",
         "target": "<= 0.1",
         "target_op": "<=", "target_value": 0.1,
         "note": "CPU time, one core, town map, best of 5 x 2000 scans"},
        {"name": "scan kernel only (no Python wrapper)", "value": per_kernel_ms, "unit": "ms/scan"},
        {"name": "count_visible_unknown 360 rays 10 m", "value": per_point_ms, "unit": "ms/point",
         "note": "half-explored map, 2000 points"},
    ]
