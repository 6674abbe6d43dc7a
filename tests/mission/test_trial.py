"""run_trial: bad input refused before any work; the starts."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.mission import choose_starts, run_trial
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid

from .conftest import Exploding
from .conftest import mission_config as _config


# -- bad input ------------------------------------------------------------------------------
def test_map_without_free_edge_is_refused_before_work():
    cells = np.full((40, 40), OCCUPIED, dtype=np.uint8)
    cells[5:35, 5:35] = FREE
    with pytest.raises(ValueError, match="no free cell on its edge"):
        run_trial(OccupancyGrid(cells), _config(), np.random.default_rng(0), predictor=Exploding())


def test_more_robots_than_start_cells_is_refused_before_work():
    cells = np.full((40, 40), OCCUPIED, dtype=np.uint8)
    cells[1:39, 1:39] = FREE
    cells[0, 18:21] = FREE  # a three-cell gate: room for at most a robot or two
    with pytest.raises(ValueError, match="n_robots"):
        run_trial(OccupancyGrid(cells), _config(n_robots=8), np.random.default_rng(0), predictor=Exploding())


def test_truth_must_be_a_map():
    with pytest.raises(ValueError, match="Town or an OccupancyGrid"):
        run_trial(np.zeros((10, 10)), _config(), np.random.default_rng(0))


# -- starts ---------------------------------------------------------------------------------
def test_team_starts_together_on_free_edge_cells(town):
    starts = choose_starts(town.grid, _config(), np.random.default_rng(0))
    rows, cols = town.grid.world_to_cell(starts[:, 0], starts[:, 1])
    h, w = town.grid.shape
    assert np.all(town.grid.cells[rows, cols] == FREE)
    assert np.all((rows == 0) | (rows == h - 1) | (cols == 0) | (cols == w - 1))
    gaps = np.linalg.norm(starts[:, None] - starts[None], axis=2)[np.triu_indices(3, 1)]
    assert gaps.min() >= 2.0 - 1e-9 and gaps.max() < 10.0  # together, but not on top of each other


