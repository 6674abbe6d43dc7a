"""The field's exploration baselines: nearest frontier and coordinated frontier assignment.

Both choose among the task pool's tasks that lie at a frontier (a known-free cell 4-adjacent to
an unknown cell): a task is a *frontier task* when a cell of a frontier cluster of at least
``min_frontier_cells`` cells (Yamauchi's smallest frontier region) lies within the task set's
``cover_radius_m`` of it.  That is the radius within which the covering task set puts a task
for every frontier cell, so every frontier has a frontier task, and a robot standing on one sees
past the frontier (the lidar reaches farther than the radius).  They ignore the rewards: these
baselines know nothing but the observed map.

**Nearest frontier** (Yamauchi, "A frontier-based approach for autonomous exploration",
IEEE CIRA 1997; the multi-robot version: Yamauchi, "Frontier-based exploration using multiple
robots", Agents 1998).  Each robot drives to the frontier nearest to it by travel time on the
known map, on its own: robots do not coordinate, so two of them may pick the same frontier.
Choices the paper leaves open:

* the target is a frontier *task* of the pool (the pool proposes tasks along every frontier
  cluster of at least ``min_frontier_cells`` cells, and with the covering task set every
  frontier cell lies within ``cover_radius_m`` of one), not the centroid of a frontier region
  (a centroid can lie in unknown space or behind a wall);
* distance is the mission's travel time (geodesic on the known map, unknown cells free), as
  Yamauchi's path distance on the grid;
* a robot keeps its current target while that target is still a frontier task and the new
  nearest one is not nearer by more than ``switch_margin_s`` (Yamauchi drives to a frontier
  until it is reached; re-choosing every period at no cost makes a robot dither between two
  equally near frontiers).

**Coordinated frontier** (Burgard, Moors, Stachniss and Schneider, "Coordinated multi-robot
exploration", IEEE T-RO 21(3), 2005).  Targets are assigned greedily, one robot at a time: the
pair (robot i, target t) with the largest ``U_t - beta * V_i(t)`` is fixed, then the utility of
every target t' is reduced by the probability that t' is seen from t,
``U_t' <- U_t' - P(|t - t'|)``, so the next robot prefers frontiers away from it.  Choices:

* utilities start at 1 for every frontier task (the paper's choice);
* ``V_i(t)`` is robot i's travel time to t divided by the largest finite travel time of any
  robot to any frontier task this period (the paper uses costs relative to the largest cost,
  so that ``beta`` is unitless); ``beta = 1`` as in the paper;
* ``P(d) = max(0, 1 - d / range_m)``, a linear fall-off to the lidar range (the paper estimates
  the visibility distribution from data; linear is its simplest stand-in and says that a
  target at the sensor's range from another adds nothing seen twice);
* with more robots than frontier tasks, the extra robots repeat the procedure over the targets
  at their discounted utilities (several robots may then share a target, as in the paper).

Both run as mission allocators (:class:`NearestFrontierAllocator`,
:class:`CoordinatedFrontierAllocator`, registered as ``nearest-frontier`` and
``coordinated-frontier`` in :mod:`genexplore.mission.plugins`): every prediction period each
robot gets its target, followed by its next nearest unclaimed frontier tasks up to ACBBA's
bundle size (so it does not wait for the next allocation when it arrives early), through the
same mission, metrics and logs as ACBBA.  A robot that reaches no frontier task idles; the
trial ends when no task is left.
"""

from __future__ import annotations

import numpy as np

from genexplore.allocation.allocator import AllocationRequest, AllocatorSetup, Assignment
from genexplore.core.config import check_number, check_positive
from genexplore.core.errors import InputError


def frontier_tasks(cells: np.ndarray, tasks_rc: np.ndarray, radius_cells: float, min_cells: int = 1) -> np.ndarray:
    """Bool ``[T]``: which tasks (``tasks_rc`` ``[T, 2]`` fractional (row, col) cells) have a
    cell of a frontier cluster (8-connected, at least ``min_cells`` cells) of ``cells`` within
    ``radius_cells``."""
    from scipy.spatial import cKDTree

    from genexplore.allocation.clusters import frontier_mask, label_clusters

    tasks_rc = np.asarray(tasks_rc, dtype=np.float64).reshape(-1, 2)
    cl = label_clusters(frontier_mask(np.asarray(cells)))
    keep = cl.sizes[cl.lab] >= min_cells
    front = np.stack([cl.rows[keep], cl.cols[keep]], axis=1)
    if len(tasks_rc) == 0 or len(front) == 0:
        return np.zeros(len(tasks_rc), dtype=bool)
    # cell centres: a task at fractional cell (r, c) is within radius of frontier cell (i, j)
    # when the centre (i + 0.5, j + 0.5) is
    dist, _ = cKDTree(front + 0.5).query(tasks_rc, k=1, distance_upper_bound=float(radius_cells) + 1e-9)
    return np.isfinite(dist)


def _check_travel(travel_s: np.ndarray, is_frontier: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    travel_s = np.asarray(travel_s, dtype=np.float64)
    is_frontier = np.asarray(is_frontier, dtype=bool)
    if travel_s.ndim != 2 or travel_s.shape[1] != is_frontier.shape[0]:
        raise InputError(f"travel_s must be [robots, tasks] with {is_frontier.shape[0]} tasks, got {travel_s.shape}")
    if np.isnan(travel_s).any() or (travel_s < 0).any():
        raise InputError("travel_s must hold non-negative times (inf for unreachable)")
    return travel_s, is_frontier


def nearest_frontier(travel_s: np.ndarray, is_frontier: np.ndarray, current: list[int | None] | None = None,
                     switch_margin_s: float = 0.0) -> list[int | None]:
    """Per robot, the index of the reachable frontier task nearest to it (None when it reaches
    none).  ``current[i]``: robot i's present target index, kept when it is still a reachable
    frontier task and the nearest is not more than ``switch_margin_s`` nearer."""
    travel_s, is_frontier = _check_travel(travel_s, is_frontier)
    check_number("switch_margin_s", switch_margin_s, low=0.0)
    cost = np.where(is_frontier[None, :], travel_s, np.inf)
    out: list[int | None] = []
    for i, row in enumerate(cost):
        best = int(np.argmin(row)) if row.size else -1
        if best < 0 or not np.isfinite(row[best]):
            out.append(None)
            continue
        keep = current[i] if current is not None and i < len(current) else None
        if keep is not None and 0 <= keep < row.size and np.isfinite(row[keep]) \
                and row[keep] - row[best] <= switch_margin_s:
            best = keep
        out.append(best)
    return out


def coordinated_frontier(travel_s: np.ndarray, tasks_m: np.ndarray, is_frontier: np.ndarray, range_m: float,
                         beta: float = 1.0) -> list[int | None]:
    """Per robot, the index of its frontier task under Burgard et al.'s greedy assignment with
    utility discounting (module docstring); None for a robot that reaches no frontier task."""
    travel_s, is_frontier = _check_travel(travel_s, is_frontier)
    range_m = check_positive("range_m", range_m)
    beta = check_number("beta", beta, low=0.0)
    tasks_m = np.asarray(tasks_m, dtype=np.float64).reshape(-1, 2)
    n_robots = travel_s.shape[0]
    out: list[int | None] = [None] * n_robots
    cand = np.flatnonzero(is_frontier)
    if cand.size == 0 or n_robots == 0:
        return out
    cost = travel_s[:, cand]
    finite = np.isfinite(cost)
    if not finite.any():
        return out
    scale = float(cost[finite].max()) or 1.0
    rel = np.where(finite, cost / scale, np.inf)
    utility = np.ones(cand.size)
    pts = tasks_m[cand]
    free = [i for i in range(n_robots) if finite[i].any()]
    while free:
        score = utility[None, :] - beta * rel[free]
        k = int(np.argmax(score))
        r, t = divmod(k, cand.size)
        robot = free.pop(r)
        out[robot] = int(cand[t])
        d = np.hypot(*(pts - pts[t]).T)
        utility = utility - np.maximum(0.0, 1.0 - d / range_m)
    return out


class _FrontierAllocator:
    """The shared part of the two baselines: which pool tasks are frontier tasks, and every
    robot's travel time to them (the mission's :data:`~genexplore.allocation.allocator.TravelTime`)."""

    def __init__(self, setup: AllocatorSetup):
        cfg = setup.config
        self.radius_m = float(cfg.tasks.cover_radius_m)
        self.min_cells = int(cfg.tasks.min_frontier_cells)
        self.range_m = float(cfg.lidar.range_m)
        self.queue_len = int(cfg.acbba.bundle_size)
        self.targets: dict[int, int] = {}  # robot -> task id it drives to

    def _frontier(self, request: AllocationRequest) -> tuple[np.ndarray, np.ndarray]:
        grid = request.team_map
        tasks_m = np.asarray(request.tasks_m, dtype=np.float64).reshape(-1, 2)
        rc = np.stack([(tasks_m[:, 1] - grid.origin_m[1]) / grid.resolution_m,
                       (tasks_m[:, 0] - grid.origin_m[0]) / grid.resolution_m], axis=1)
        is_f = frontier_tasks(grid.cells, rc, self.radius_m / grid.resolution_m, self.min_cells)
        travel = np.full((len(request.positions_m), len(tasks_m)), np.inf)
        if is_f.any():
            idx = np.flatnonzero(is_f)
            for i, xy in enumerate(np.asarray(request.positions_m, dtype=np.float64)):
                travel[i, idx] = request.travel_time(i, xy, tasks_m[idx])
        return travel, is_f

    def _answer(self, request: AllocationRequest, picks: list[int | None], travel: np.ndarray,
                is_f: np.ndarray) -> Assignment:
        """Each robot's target first, then its next nearest frontier tasks that are no other
        robot's target (up to the bundle size), so a robot that reaches its target before the
        next allocation drives on instead of waiting for it."""
        ids = np.asarray(request.task_ids, dtype=np.int64)
        self.targets = {i: int(ids[k]) for i, k in enumerate(picks) if k is not None}
        taken = {k for k in picks if k is not None}
        queues = {}
        for i, k in enumerate(picks):
            if k is None:
                continue
            rest = [j for j in np.argsort(travel[i], kind="stable")
                    if is_f[j] and np.isfinite(travel[i, j]) and j != k and j not in taken]
            queues[i] = [int(ids[j]) for j in [k, *rest][: self.queue_len]]
        return Assignment(queues)


class NearestFrontierAllocator(_FrontierAllocator):
    """Yamauchi's nearest-frontier exploration (module docstring): every robot drives to its
    nearest frontier task, keeping its target unless another is ``switch_margin_s`` nearer."""

    #: How much nearer (s) another frontier must be before a robot leaves its target.
    switch_margin_s = 2.5

    def allocate(self, request: AllocationRequest) -> Assignment:
        travel, is_f = self._frontier(request)
        index = {int(t): k for k, t in enumerate(np.asarray(request.task_ids, dtype=np.int64))}
        current = [index.get(self.targets.get(i, -1)) for i in range(len(travel))]
        return self._answer(request, nearest_frontier(travel, is_f, current, self.switch_margin_s), travel, is_f)


class CoordinatedFrontierAllocator(_FrontierAllocator):
    """Burgard et al.'s coordinated exploration (module docstring): greedy assignment of
    frontier tasks by utility minus relative travel cost, with the utility of frontiers in
    sight of an assigned one discounted (``beta`` = 1, visibility linear to the lidar range)."""

    beta = 1.0

    def allocate(self, request: AllocationRequest) -> Assignment:
        travel, is_f = self._frontier(request)
        picks = coordinated_frontier(travel, request.tasks_m, is_f, self.range_m, self.beta)
        return self._answer(request, picks, travel, is_f)
