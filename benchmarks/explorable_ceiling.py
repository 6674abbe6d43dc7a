"""How much of a map a team can ever see: the explored fraction no exploration method can pass.

A robot of radius ``r`` stands only on free cells at least ``r`` (plus half a cell) from every
obstacle, and only in the region of such cells its start is in (the mission's region starts
pick the largest).  From there a lidar of the mission's range and ray count sees what its rays
reach.  This script scans from every reachable cell on a lattice of ``--step-m`` and reports
the share of the map's observable cells (``world.grid.observable_mask``, the cells the
explored fraction counts) that any scan saw: an upper bound (up to the lattice) on the
explored fraction of any method, and through it on the predicted-map accuracy that exploring
alone can reach (the cells never seen are left to the predictor).

    python benchmarks/explorable_ceiling.py PLAN.yaml ... [--robot-radius-m 0.5] [--step-m 0.5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def ceiling(path: str, robot_radius_m: float, step_m: float) -> dict:
    from scipy.ndimage import label

    from genexplore.robot.lidar import LidarConfig, ray_directions, scan_kernel
    from genexplore.world.grid import FREE, observable_mask
    from genexplore.world.mapio import load_map
    from genexplore.world.starts import clearance_cells, obstacle_distance

    grid = load_map(path)
    res = grid.resolution_m
    ok = (grid.cells == FREE) & (obstacle_distance(grid) >= clearance_cells(robot_radius_m, res))
    labels, n = label(ok, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return {"map": Path(path).stem, "ceiling": 0.0, "reachable_free": 0.0}
    biggest = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    region = labels == biggest
    lidar = LidarConfig()
    cos_a, sin_a = ray_directions(lidar.n_rays)
    observable = observable_mask(grid)
    seen = np.zeros(grid.shape, dtype=np.uint8)
    stride = max(1, int(round(step_m / res)))
    rows, cols = np.nonzero(region)
    keep = (rows % stride == 0) & (cols % stride == 0)
    cells = np.ascontiguousarray(grid.cells)
    no_blocks = np.zeros((1, 1), dtype=np.int64)
    for r, c in zip(rows[keep], cols[keep]):
        scan_kernel(cells, r + 0.5, c + 0.5, lidar.range_m / res, cos_a, sin_a, seen, observable, True,
                    no_blocks, -1)
    known = (seen != 0) & observable
    return {"map": Path(path).stem, "ceiling": float(known.sum() / observable.sum()),
            "reachable_free": float(region.sum() / (grid.cells == FREE).sum()), "scans": int(keep.sum())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("maps", nargs="+")
    ap.add_argument("--robot-radius-m", type=float, default=0.5)
    ap.add_argument("--step-m", type=float, default=0.5)
    a = ap.parse_args()
    print(f"robot radius {a.robot_radius_m:g} m, scans every {a.step_m:g} m of the reachable region\n")
    print("| map | scans | reachable share of the free cells | explorable share of the observable cells |")
    print("| --- | --- | --- | --- |")
    for path in a.maps:
        r = ceiling(path, a.robot_radius_m, a.step_m)
        print(f"| {r['map']} | {r.get('scans', 0)} | {100 * r['reachable_free']:.1f} % | {100 * r['ceiling']:.1f} % |")


if __name__ == "__main__":
    main()
