"""Cluster kernels at their documented edges, found by mutation testing (``make mutate``):
clusters of one size (or one total uncertainty) come in the order of their row, then column,
and greedy covering covers a lone target too."""

from __future__ import annotations

import numpy as np

from genexplore.allocation.clusters import cover_sites, frontier_clusters, uncertainty_clusters
from genexplore.world.grid import CellState

SHAPE = (30, 50)


def _two_equal_clusters() -> np.ndarray:
    # two free 1 x 6 row segments in unknown space (every cell a frontier cell): X at row 10
    # on the right, Y at row 20 on the left; ordering by column instead of row would swap them
    mask = np.zeros(SHAPE, dtype=bool)
    mask[10, 40:46] = True
    mask[20, 3:9] = True
    return mask


def test_equal_frontier_clusters_come_by_row_then_column():
    cells = np.full(SHAPE, CellState.UNKNOWN, dtype=np.uint8)
    cells[_two_equal_clusters()] = CellState.FREE
    out = frontier_clusters(cells, 6)
    assert [(s, r) for s, r, _ in out] == [(6, 10), (6, 20)]
    # one row: by column
    cells = np.full(SHAPE, CellState.UNKNOWN, dtype=np.uint8)
    cells[10, 30:36] = cells[10, 2:8] = CellState.FREE
    assert [c // 10 for _, _, c in frontier_clusters(cells, 6)] == [0, 3]


def test_equally_uncertain_clusters_come_by_row_then_column():
    mask = _two_equal_clusters()
    unc = np.where(mask, 0.75, 0.0)  # the same total bits in both
    out = uncertainty_clusters(mask, unc, 1)
    assert [r for _, r, _ in out] == [10, 20] and out[0][0] == out[1][0] == 6 * 0.75


def test_a_lone_target_is_covered():
    sites = cover_sites(np.array([[3.0, 4.0]]), np.array([True]), np.zeros((0, 2)), 5.0)
    assert sites.tolist() == [0]
    # already covered by a task within the radius: nothing to add; an invalid one: nothing
    assert cover_sites(np.array([[3.0, 4.0]]), np.array([True]), np.array([[0.0, 0.0]]), 5.0).tolist() == []
    assert cover_sites(np.array([[3.0, 4.0]]), np.array([False]), np.zeros((0, 2)), 5.0).tolist() == []
    # just beyond the radius of the only task: covered by a new one
    far = np.array([[np.nextafter(5.0, np.inf), 0.0]])
    assert cover_sites(far, np.array([True]), np.array([[0.0, 0.0]]), 5.0).tolist() == [0]
