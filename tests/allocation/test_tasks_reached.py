"""A task reached by one robot of a team: the removal rule ``reached`` (a robot within
``reach_radius_m``, the bound included) looks at every robot, not only the first or the last,
and so does the rule that keeps a new frontier task off the robots."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.allocation.clusters import frontier_clusters
from genexplore.allocation.tasks import TaskConfig, TaskPool
from genexplore.world.grid import CellState, OccupancyGrid

RES = 0.5
SHAPE = (40, 60)  # 20 m x 30 m
REACH_M = 1.5
TASKS_M = np.array([[5.0, 5.0], [15.0, 5.0], [25.0, 5.0], [5.0, 15.0], [25.0, 15.0]])
"""Five tasks at least 10 m apart; on an all-unknown map that touches the edge none is
occupied, enclosed or observed, so ``reached`` is the only rule that can remove one."""
FAR_M = np.array([15.0, 15.0])
"""A robot position farther than the reach from every task."""


def _pool(**kw) -> TaskPool:
    frame = OccupancyGrid.full(SHAPE, resolution_m=RES)
    pool = TaskPool(frame, TaskConfig(n_initial=0, frontier=False, reach_radius_m=REACH_M, **kw),
                    np.random.default_rng(0))
    pool.add(TASKS_M)
    return pool


def _unknown() -> np.ndarray:
    return np.full(SHAPE, CellState.UNKNOWN, dtype=np.uint8)


@pytest.mark.parametrize("reacher", [0, 1, 2], ids=["first", "middle", "last"])
def test_a_task_reached_by_any_one_robot_of_three_is_removed(reacher):
    robots = np.array([FAR_M, FAR_M + [0.0, 1.0], FAR_M + [1.0, 0.0]])
    robots[reacher] = TASKS_M[3] + [0.5, -0.5]  # within reach of task 3 only
    pool = _pool()
    added, removed = pool.update(_unknown(), robots)
    assert removed.tolist() == [3] and len(added) == 0
    assert pool.ids.tolist() == [0, 1, 2, 4]
    assert pool.removal_counts == {"reached": 1, "occupied": 0, "enclosed": 0, "observed": 0, "retired": 0}


def test_each_robot_reaches_its_own_task():
    # robot k stands on task (k + 1): every robot but the first and the last counts too
    robots = TASKS_M[[1, 2, 4]] + np.array([[0.3, 0.0], [0.0, -1.0], [-1.2, 0.4]])
    pool = _pool()
    _, removed = pool.update(_unknown(), robots)
    assert sorted(removed.tolist()) == [1, 2, 4]
    assert pool.ids.tolist() == [0, 3] and pool.removal_counts["reached"] == 3
    # the same team again: nothing left to reach; the robots left, the rest stays
    _, removed = pool.update(_unknown(), robots)
    assert len(removed) == 0 and pool.removal_counts["reached"] == 3


def test_reach_is_inclusive_at_the_radius():
    # "within reach_radius_m" includes the radius itself (distances exact in binary floats)
    at = np.array([TASKS_M[0] + [REACH_M, 0.0], FAR_M])
    beyond = np.array([FAR_M, [TASKS_M[1, 0], np.nextafter(TASKS_M[1, 1] + REACH_M, np.inf)]])
    pool = _pool()
    _, removed = pool.update(_unknown(), beyond)
    assert len(removed) == 0
    _, removed = pool.update(_unknown(), at)
    assert removed.tolist() == [0]


@pytest.mark.parametrize("on_centroid", [0, 1, 2], ids=["first", "middle", "last"])
def test_no_frontier_task_is_added_on_any_robot(on_centroid):
    cells = _unknown()
    cells[:, :20] = CellState.FREE  # one frontier along column 19
    (_, r, c), = frontier_clusters(cells, 8)
    centroid_m = np.array([(c + 0.5) * RES, (r + 0.5) * RES])
    robots = np.array([[2.0, 2.0], [2.0, 18.0], [28.0, 2.0]])  # all far from the frontier
    frame = OccupancyGrid.full(SHAPE, resolution_m=RES)
    free = TaskPool(frame, TaskConfig(n_initial=0), np.random.default_rng(0))
    added, _ = free.update(cells, robots)
    assert len(added) == 1  # the centroid task, with no robot on it
    robots[on_centroid] = centroid_m
    pool = TaskPool(frame, TaskConfig(n_initial=0), np.random.default_rng(0))
    added, _ = pool.update(cells, robots)
    assert len(added) == 0 and len(pool) == 0
