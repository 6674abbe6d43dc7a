"""Retired areas of the task pool: a retired (or reached) task's area gets no new task until
the map near it changes, and the pool without the memory (the paper's) re-proposes at once."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.allocation.tasks import TaskConfig, TaskPool
from genexplore.core.errors import InputError
from genexplore.world.grid import CellState, OccupancyGrid

RES = 0.5
SHAPE = (40, 60)  # 20 m x 30 m
FAR = np.array([[1.0, 1.0]])  # a robot far from the frontier


def _cells() -> np.ndarray:
    """Left half known free, right half unknown: one straight 20 m frontier at column 29."""
    cells = np.full(SHAPE, CellState.UNKNOWN, dtype=np.uint8)
    cells[:, :30] = CellState.FREE
    return cells


def _pool(remember: bool, reached: bool = True) -> TaskPool:
    pool = TaskPool(OccupancyGrid.full(SHAPE, resolution_m=RES), TaskConfig(n_initial=0), np.random.default_rng(0))
    if remember:
        pool.enable_retirement(5.0, 4, reached=reached)
    return pool


@pytest.mark.parametrize("remember", [False, True])
def test_a_retired_task_is_re_proposed_only_without_the_memory(remember):
    pool, cells = _pool(remember), _cells()
    added, _ = pool.update(cells, FAR)
    assert len(added) == 1
    where = pool.positions_m()[0].copy()
    assert pool.retire(added, cells).tolist() == added.tolist()
    assert len(pool) == 0 and pool.removal_counts["retired"] == 1
    again, _ = pool.update(cells, FAR)
    if remember:
        assert len(again) == 0 and len(pool.retired_areas_m) == 1
    else:  # the livelock: the same frontier gives the same task at once
        assert len(again) == 1 and np.allclose(pool.positions_m()[0], where)


def test_a_retired_area_reopens_when_its_map_changes():
    pool, cells = _pool(True), _cells()
    added, _ = pool.update(cells, FAR)
    pool.retire(added, cells)
    cells[38:40, 30] = CellState.FREE  # 2 new cells (< 4): not enough, nothing proposed
    assert len(pool.update(cells, FAR)[0]) == 0 and pool.n_reopened == 0
    cells[18:23, 30:32] = CellState.FREE  # 10 more cells inside the area's box
    again, _ = pool.update(cells, FAR)
    assert pool.n_reopened == 1 and len(pool.retired_areas_m) == 0 and len(again) == 1


def test_a_reached_task_is_remembered_and_new_cells_elsewhere_do_not_reopen_it():
    pool, cells = _pool(True), _cells()
    added, _ = pool.update(cells, FAR)
    at = pool.positions_m()[0].copy()
    _, removed = pool.update(cells, at[None, :])  # a robot stands on it: reached
    assert removed.tolist() == added.tolist() and pool.removal_counts["reached"] == 1
    cells[0:3, 30:33] = CellState.FREE  # new cells 8 m away, outside the 5 m box
    again, _ = pool.update(cells, FAR)
    assert all(np.abs(p - at).max() >= 5.0 for p in pool.positions_m()[len(pool) - len(again):])
    assert pool.n_reopened == 0


def test_reached_tasks_are_forgotten_unless_asked_for():
    pool, cells = _pool(True, reached=False), _cells()
    pool.update(cells, FAR)
    at = pool.positions_m()[0].copy()
    pool.update(cells, at[None, :])  # reached
    again, _ = pool.update(cells, FAR)
    assert len(pool.retired_areas_m) == 0 and len(again) == 1 and np.allclose(pool.positions_m()[0], at)


def test_retire_ignores_unknown_ids_and_checks_its_settings():
    pool, cells = _pool(True), _cells()
    assert len(pool.retire([12345], cells)) == 0 and pool.removal_counts["retired"] == 0
    with pytest.raises(InputError, match="radius_m"):
        pool.enable_retirement(0.0, 4)
    with pytest.raises(InputError, match="reopen_cells"):
        pool.enable_retirement(5.0, 0)
