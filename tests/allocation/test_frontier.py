"""The field's baselines: nearest frontier (Yamauchi 1997) and coordinated frontier (Burgard 2005)."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.allocation.frontier import coordinated_frontier, frontier_tasks, nearest_frontier
from genexplore.core.errors import InputError
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN

INF = np.inf


def test_frontier_tasks_are_those_near_a_free_cell_next_to_unknown():
    cells = np.full((10, 10), UNKNOWN, np.uint8)
    cells[:, :5] = FREE
    cells[:, 4] = OCCUPIED  # a wall: no frontier on the left
    cells[0:3, 4] = FREE    # a door: frontier at (0..2, 4)
    tasks = np.array([[1.5, 4.5], [8.5, 3.5], [1.5, 1.5]])  # (row, col) cell centres
    assert frontier_tasks(cells, tasks, 1.0).tolist() == [True, False, False]
    assert frontier_tasks(cells, tasks, 3.1).tolist() == [True, False, True]
    assert frontier_tasks(np.full((4, 4), FREE, np.uint8), tasks, 5.0).tolist() == [False] * 3


def test_nearest_frontier_picks_each_robots_nearest_frontier_without_coordination():
    travel = np.array([[5.0, 1.0, 2.0], [6.0, 1.5, 9.0], [INF, INF, INF]])
    is_f = np.array([True, True, True])
    assert nearest_frontier(travel, is_f) == [1, 1, None]  # two robots share a frontier
    assert nearest_frontier(travel, np.array([True, False, True])) == [2, 0, None]
    # hysteresis: the current target is kept unless the nearest is nearer by more than the margin
    assert nearest_frontier(travel, is_f, current=[2, 2, None], switch_margin_s=1.5) == [2, 1, None]
    assert nearest_frontier(travel, is_f, current=[0, None, None], switch_margin_s=1.0) == [1, 1, None]


def test_coordinated_frontier_spreads_robots_by_utility_discounting():
    # two frontier clusters far apart (A near both robots, B a bit farther): nearest frontier sends
    # both robots to A; Burgard's discounting sends the second to B
    tasks_m = np.array([[0.0, 0.0], [0.5, 0.0], [30.0, 0.0]])
    travel = np.array([[1.0, 1.2, 8.0], [1.1, 1.3, 6.0]])
    is_f = np.ones(3, bool)
    assert nearest_frontier(travel, is_f) == [0, 0]
    assert coordinated_frontier(travel, tasks_m, is_f, range_m=10.0) == [0, 2]
    # a chosen target is discounted to zero utility for the others (it is seen from itself);
    # targets out of its sight keep theirs, so the second robot takes the next-cheapest
    far = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])
    assert coordinated_frontier(travel, far, is_f, range_m=10.0) == [0, 1]
    # the pair with the best score goes first, whichever robot it is: a third robot next to the
    # far cluster takes it, and the second robot is left the discounted near target
    three = np.vstack([travel, [1.0, 1.0, 1.0]])
    assert coordinated_frontier(three, tasks_m, is_f, range_m=10.0) == [0, 1, 2]
    assert coordinated_frontier(travel, tasks_m, np.zeros(3, bool), range_m=10.0) == [None, None]


def test_baselines_refuse_malformed_inputs():
    with pytest.raises(InputError, match="travel_s must be"):
        nearest_frontier(np.zeros(3), np.ones(3, bool))
    with pytest.raises(InputError, match="non-negative"):
        nearest_frontier(np.array([[np.nan]]), np.ones(1, bool))
    with pytest.raises(InputError, match="range_m"):
        coordinated_frontier(np.zeros((1, 1)), np.zeros((1, 2)), np.ones(1, bool), range_m=0.0)
