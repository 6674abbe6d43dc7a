"""Exploration metrics of a stack of predicted maps, found by mutation testing
(``make mutate``): a ``[K, H, W]`` stack of samples is averaged over the samples (axis 0) before
it is scored, as one ``[H, W]`` probability map would be; and a map with no observable cell
counts as fully explored, one with nothing known as not explored at all."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.world.grid import CellState, observable_mask
from genexplore.world.metrics import exploration_metrics

F, O, U = CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN


def _map():
    truth = np.full((5, 7), F, dtype=np.uint8)  # H != W != K: a wrong axis cannot line up
    truth[1:3, 2:5] = O
    obs = np.full(truth.shape, U, dtype=np.uint8)
    obs[:, :2] = truth[:, :2]
    return obs, truth, observable_mask(truth)


def test_a_stack_of_samples_is_scored_by_its_mean():
    obs, truth, observable = _map()
    right = (truth == O).astype(np.float64)
    # three samples: the first is all wrong, the other two right; their mean is right
    # everywhere (2/3 on the occupied cells, 1/3 on the free ones)
    stack = np.stack([1.0 - right, right, right])
    mean = exploration_metrics(obs, truth, observable, stack.mean(axis=0))
    m = exploration_metrics(obs, truth, observable, stack)
    assert m == mean
    assert m["pred_acc_all"] == 1.0 and m["pred_acc_observable"] == 1.0
    # the first sample alone is wrong wherever it predicts
    first = exploration_metrics(obs, truth, observable, stack[:1])
    assert first["pred_acc_all"] < 0.5
    # a float32 or integer stack the same
    assert exploration_metrics(obs, truth, observable, stack.astype(np.float32)) == mean
    assert exploration_metrics(obs, truth, observable, stack.astype(np.uint8)) == mean
    with pytest.raises(InputError, match=r"\[K, H, W\]"):
        exploration_metrics(obs, truth, observable, stack[:, :, :3])


def test_no_observable_cell_counts_as_explored_and_none_known_as_unexplored():
    obs, truth, observable = _map()
    m = exploration_metrics(obs, truth, np.zeros(truth.shape, bool))
    assert m["explored"] == 1.0 and np.isnan(m["obs_acc_observable"])
    nothing = np.full(truth.shape, U, dtype=np.uint8)  # the start of a mission: nothing known yet
    m = exploration_metrics(nothing, truth, observable)
    assert m["explored"] == 0.0 and m["known_all"] == 0.0 and m["obs_acc_observable"] == 0.5
