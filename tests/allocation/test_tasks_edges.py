"""Task-pool rules at their edges, found by mutation testing (``make mutate``): a task on the
map's far edge or just outside reads its edge cell, a fully known map with no frontier left
finishes every known task as ``observed``, a proposal skipped for the spacing does not stop
the smaller clusters after it, and the added-task counters add up over updates."""

from __future__ import annotations

import numpy as np

from genexplore.allocation.tasks import TaskConfig, TaskPool
from genexplore.world.grid import CellState, OccupancyGrid

RES = 0.5
SHAPE = (40, 60)  # 20 m x 30 m
U, F, O = CellState.UNKNOWN, CellState.FREE, CellState.OCCUPIED


def _pool(**kw) -> TaskPool:
    cfg = TaskConfig(**{"n_initial": 0, **kw})
    return TaskPool(OccupancyGrid.full(SHAPE, resolution_m=RES), cfg, np.random.default_rng(0))


def test_tasks_on_and_beyond_the_far_edges_read_the_edge_cells():
    # the map's four corners and edges, exactly on the far edge (x = 30 m, y = 20 m: outside the
    # last cell's half-open interval) and a little outside: each reads its nearest edge cell
    pool = _pool(frontier=False)
    pool.add(np.array([[30.0, 20.0], [30.0, 10.0], [15.0, 20.0], [0.0, 0.0], [-0.2, 10.0], [15.0, -0.3]]))
    cells = np.full(SHAPE, U, dtype=np.uint8)
    cells[1:-1, 1:-1] = F  # the inner cells free, the outer ring unknown for now
    _, removed = pool.update(cells, np.zeros((0, 2)))
    assert len(removed) == 0  # every task sits on an unknown edge cell that touches the map edge
    cells[-1, :] = O  # the top row ...
    cells[:, -1] = O  # ... and the right column become walls
    _, removed = pool.update(cells, np.zeros((0, 2)))
    assert sorted(removed.tolist()) == [0, 1, 2]
    assert pool.removal_counts["occupied"] == 3
    cells[0, :] = O
    cells[:, 0] = O  # the bottom row and the left column too
    _, removed = pool.update(cells, np.zeros((0, 2)))
    assert sorted(removed.tolist()) == [3, 4, 5] and pool.removal_counts["occupied"] == 6


def test_a_map_without_frontier_finishes_every_known_task_as_observed():
    pool = _pool(frontier=False, done_radius_m=1.0)
    pool.add(np.array([[5.25, 5.25], [20.25, 15.25], [29.9, 19.9]]))
    cells = np.full(SHAPE, F, dtype=np.uint8)
    cells[5:8, 5:8] = O  # a building, every cell of the map known: no frontier anywhere
    _, removed = pool.update(cells, np.zeros((0, 2)))
    assert sorted(removed.tolist()) == [0, 1, 2] and len(pool) == 0
    assert pool.removal_counts == {"reached": 0, "occupied": 0, "enclosed": 0, "observed": 3, "retired": 0}


def _segments(*segments):
    """An unknown map with free one-cell-wide column segments ``(col, row0, row1)``: every cell
    of a segment is a frontier cell, and segments a column or more apart are separate clusters."""
    cells = np.full(SHAPE, U, dtype=np.uint8)
    for col, r0, r1 in segments:
        cells[r0:r1, col] = F
    return cells


def test_a_proposal_skipped_for_the_spacing_does_not_stop_the_smaller_ones():
    # clusters by size: A (20 cells, col 10), B (10 cells, 2 m from A: skipped, too close to
    # A's new task), C (9 cells, far away): C still gets its task
    cells = _segments((10, 5, 25), (14, 10, 20), (50, 5, 14))
    pool = _pool(min_frontier_cells=8, min_task_spacing_m=5.0)
    added, _ = pool.update(cells, np.zeros((0, 2)))
    cols = sorted(int(x / RES) for x, _ in pool.positions_m())
    assert len(added) == 2 and cols == [10, 50]
    assert pool.n_frontier_added == 2


def test_the_added_counters_add_up_over_updates():
    pool = _pool(min_frontier_cells=8)
    pool.update(_segments((10, 5, 25)), np.zeros((0, 2)))
    assert pool.n_frontier_added == 1
    pool.update(_segments((10, 5, 25), (50, 5, 25)), np.zeros((0, 2)))
    assert pool.n_frontier_added == 2 and len(pool) == 2
    unc = np.zeros(SHAPE)
    unc[30:34, 30:34] = 0.9  # an uncertain unknown patch far from both frontier tasks
    cov = _pool(min_frontier_cells=8, uncertainty_tasks=True, min_uncertainty_cells=4)
    cov.update(_segments((10, 5, 25)), np.zeros((0, 2)), unc)
    assert (cov.n_frontier_added, cov.n_uncertainty_added) == (1, 1)
    unc[5:9, 40:44] = 0.9  # a second patch
    cov.update(_segments((10, 5, 25)), np.zeros((0, 2)), unc)
    assert (cov.n_frontier_added, cov.n_uncertainty_added) == (1, 2) and len(cov) == 3


def test_a_task_a_robot_reaches_counts_as_reached_whatever_else_holds():
    # three tasks, each reached by a robot and each also finished another way: on a known
    # occupied cell, inside an enclosed unknown room, on a known cell far from any frontier
    pool = _pool(frontier=False, done_radius_m=1.0)
    pool.add(np.array([[5.25, 5.25], [15.25, 10.25], [25.25, 15.25]]))  # cells (10,10) (20,30) (30,50)
    cells = np.full(SHAPE, F, dtype=np.uint8)
    cells[10, 10] = O
    cells[18:23, 28:33] = O
    cells[19:22, 29:32] = U  # a walled room around task 1: enclosed
    robots = pool.positions_m() + [0.5, 0.0]
    _, removed = pool.update(cells, robots)
    assert sorted(removed.tolist()) == [0, 1, 2]
    assert pool.removal_counts == {"reached": 3, "occupied": 0, "enclosed": 0, "observed": 0, "retired": 0}
