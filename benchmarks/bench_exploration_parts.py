"""Speed of the exploration building blocks on a 200 x 200 town map, one core.

Timed on a partly explored town (three robots' scans along random walks): the generative
entropy update (K = 1 and K = 8 samples, plus reading the entropy), each reward for 200
tasks, the planner's geodesic cost map (one Dijkstra), its incremental update, a plan (from a
cached search and from scratch), and the task pool update with frontier extraction.  Times
are CPU time of this process (``time.process_time``), best of a few repeats: the machine is
shared, and wall-clock time would count other jobs.
"""

from __future__ import annotations

import time

import numpy as np

from genexplore.allocation.clusters import frontier_clusters
from genexplore.allocation.rewards import make_reward
from genexplore.allocation.tasks import TaskConfig, TaskPool
from genexplore.robot.planner import GridPlanner
from genexplore.uncertainty.signals import GenerativeEntropy, SignalConfig
from genexplore.world.grid import FREE, OccupancyGrid

RES = 0.5


def _best_ms(fn, repeats: int = 7, inner: int = 1) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(inner):
            fn()
        best = min(best, (time.process_time() - t0) / inner)
    return best * 1e3


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A town truth, a partly explored observed map and the robots' final positions."""
    from genexplore.robot.lidar import Lidar, LidarConfig
    from genexplore.world.town import TownConfig, generate_town

    truth = generate_town(TownConfig(), rng).grid.cells
    lidar = Lidar(LidarConfig(range_m=10.0, n_rays=360), resolution_m=RES)
    observed = np.zeros_like(truth)
    free_r, free_c = np.nonzero(truth == FREE)
    robots = []
    for _ in range(3):
        k = rng.integers(free_r.size)
        r, c = free_r[k], free_c[k]
        for _ in range(60):  # a short random walk on free cells
            lidar.scan(truth, (c + 0.5) * RES, (r + 0.5) * RES, observed)
            dr, dc = rng.integers(-3, 4, size=2)
            nr, nc = np.clip(r + dr, 0, 199), np.clip(c + dc, 0, 199)
            if truth[nr, nc] == FREE:
                r, c = nr, nc
        robots.append(((c + 0.5) * RES, (r + 0.5) * RES))
    return truth, observed, np.array(robots)


def run() -> list[dict]:
    rng = np.random.default_rng(0)
    truth, observed, robots = _scene(rng)
    grid = OccupancyGrid(observed, RES)
    known = float((observed != 0).mean())
    note_map = f"200x200 town, {known:.0%} of cells known"
    rows: list[dict] = []

    # -- generative entropy --------------------------------------------------------------
    pred1 = (rng.random((200, 200)) < 0.15).astype(np.float32)
    pred8 = (rng.random((8, 200, 200)) < 0.15).astype(np.float32)
    prob1 = rng.random((200, 200)).astype(np.float32)
    ent = GenerativeEntropy((200, 200), SignalConfig())
    ent.update(pred1, observed)
    rows.append({"name": "entropy update K=1 (binary)",
                 "value": _best_ms(lambda: ent.update(pred1, observed), inner=20),
                 "unit": "ms", "target": "<= 1", "target_op": "<=", "target_value": 1.0, "note": "200x200"})
    rows.append({"name": "entropy update K=1 (probabilities)",
                 "value": _best_ms(lambda: ent.update(prob1, observed), inner=20), "unit": "ms", "target": "<= 1",
                 "target_op": "<=", "target_value": 1.0})
    rows.append({"name": "entropy update K=8, mean rule",
                 "value": _best_ms(lambda: ent.update(pred8, observed), inner=10),
                 "unit": "ms"})
    each = GenerativeEntropy((200, 200), SignalConfig(samples="each"))
    rows.append({"name": "entropy update K=8, each rule",
                 "value": _best_ms(lambda: each.update(pred8, observed), inner=10),
                 "unit": "ms"})

    def update_and_read() -> None:
        ent.update(pred1, observed)
        ent.entropy

    rows.append({"name": "entropy update K=1 + read entropy", "value": _best_ms(update_and_read, inner=20),
                 "unit": "ms", "target": "<= 1", "target_op": "<=", "target_value": 1.0})
    entropy = ent.entropy

    # -- rewards, 200 tasks ----------------------------------------------------------------
    tasks = np.column_stack([rng.uniform(0, 100, 200), rng.uniform(0, 100, 200)])
    for name in ("constant", "visible", "generative"):
        make_reward(name)(grid, entropy, tasks[:2])  # numba compile / cache load
        # a fresh reward each time: the visible counts are kept between calls on one reward
        rows.append({"name": f"reward '{name}', 200 tasks",
                     "value": _best_ms(lambda: make_reward(name)(grid, entropy, tasks)),
                     "unit": "ms", "note": note_map if name == "visible" else ""})
    kept = make_reward("visible")
    kept(grid, entropy, tasks)
    rows.append({"name": "reward 'visible', 200 tasks, map unchanged since the last call",
                 "value": _best_ms(lambda: kept(grid, entropy, tasks), inner=5), "unit": "ms",
                 "note": "counts kept per task while the map near it is unchanged"})

    # -- planner ---------------------------------------------------------------------------
    def cost_map() -> None:
        fresh = GridPlanner(RES, robot_radius_m=0.5)  # a full blocked-map build and a fresh search
        fresh.update(observed)
        fresh.cost_map_m(robots[0])

    rows.append({"name": "planner update + geodesic cost map (1 Dijkstra)", "value": _best_ms(cost_map), "unit": "ms",
                 "note": "numba bucket-queue Dijkstra, 8-connected"})
    half = observed.copy()
    half[:, 100:] = 0  # the right half still unknown

    best_s = float("inf")
    for _ in range(7):
        grown = GridPlanner(RES, robot_radius_m=0.5)
        grown.update(half)
        t0 = time.process_time()
        grown.update(observed)  # stamps only the obstacles seen since
        best_s = min(best_s, time.process_time() - t0)
    rows.append({"name": "planner update with new obstacles (incremental inflation)",
                 "value": best_s * 1e3, "unit": "ms", "note": "half the map newly seen"})
    planner = GridPlanner(RES, robot_radius_m=0.5)
    planner.update(observed)
    planner.cost_map_m(robots[0])
    rows.append({"name": "travel_time_s, 200 goals (cached cost map)",
                 "value": _best_ms(lambda: planner.travel_time_s(robots[0], tasks, 1.0), inner=20), "unit": "ms"})
    far = tasks[np.argmax(np.linalg.norm(tasks - robots[0], axis=1))]
    rows.append({"name": "plan one path across the map (search cached by travel_time_s)",
                 "value": _best_ms(lambda: planner.plan(robots[0], far)), "unit": "ms"})

    def plan_fresh() -> None:
        fresh = GridPlanner(RES, robot_radius_m=0.5)
        fresh.update(observed)
        fresh.plan(robots[0], far)

    rows.append({"name": "planner update + plan one path across the map (fresh search)",
                 "value": _best_ms(plan_fresh), "unit": "ms"})

    # -- tasks -----------------------------------------------------------------------------
    rows.append({"name": "frontier extraction (label + centroids)",
                 "value": _best_ms(lambda: frontier_clusters(observed, 8), inner=5), "unit": "ms", "note": note_map})

    def pool_update() -> None:
        pool = TaskPool(grid, TaskConfig(n_initial=40), np.random.default_rng(1))
        pool.update(observed, robots)

    rows.append({"name": "TaskPool create (40 Halton) + update with frontiers", "value": _best_ms(pool_update),
                 "unit": "ms"})
    pool = TaskPool(grid, TaskConfig(n_initial=40), np.random.default_rng(1))
    rows.append({"name": "TaskPool update without frontiers",
                 "value": _best_ms(lambda: pool.update(observed, robots, extract_frontiers=False), inner=5),
                 "unit": "ms"})
    return rows
