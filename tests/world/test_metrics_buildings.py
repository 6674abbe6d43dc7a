"""Building counts of :func:`~genexplore.world.metrics.prediction_metrics` without a label map,
found by mutation testing (``make mutate``): buildings are the *8*-connected components of the
occupied cells (two blocks touching at a corner are one building), a one-cell building counts,
and a building seen at a single cell is partly seen."""

from __future__ import annotations

import numpy as np

from genexplore.world.grid import CellState
from genexplore.world.metrics import prediction_metrics

F, O, U = CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN


def _truth() -> np.ndarray:
    truth = np.full((8, 10), F, dtype=np.uint8)
    truth[1:3, 1:3] = O  # two 2 x 2 blocks touching at a corner: one building ...
    truth[3:5, 3:5] = O
    truth[6, 8] = O  # ... and a one-cell building
    return truth


def test_corner_touching_blocks_are_one_building_and_a_single_cell_counts():
    truth = _truth()
    obs = np.full(truth.shape, U, dtype=np.uint8)  # nothing seen: both buildings unseen
    m = prediction_metrics(np.zeros(truth.shape), obs, truth)
    assert m["n_unseen_buildings"] == 2 and m["n_found"] == 0
    # predicted right everywhere: both found
    m = prediction_metrics((truth == O).astype(float), obs, truth)
    assert m["n_unseen_buildings"] == 2 and m["n_found"] == 2


def test_a_building_seen_at_one_cell_is_partly_seen():
    truth = _truth()
    obs = np.full(truth.shape, U, dtype=np.uint8)
    obs[1, 1] = O  # one cell of the corner-touching building seen
    m = prediction_metrics(np.zeros(truth.shape), obs, truth)
    assert m["n_unseen_buildings"] == 1  # the one-cell building only
    assert m["n_partly_seen_unknown"] == 7 and m["tp_partly_seen"] == 0  # the other 7 cells
    m = prediction_metrics((truth == O).astype(float), obs, truth)
    assert m["tp_partly_seen"] == 7
