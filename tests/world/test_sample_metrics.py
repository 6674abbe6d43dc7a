"""Per-sample measures (:mod:`genexplore.world.sample_metrics`) on hand-made grids, each number
counted by hand in the comments."""

from __future__ import annotations

import math

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.world.grid import CellState
from genexplore.world.metrics import building_labels, prediction_metrics
from genexplore.world.sample_metrics import pool_sample_metrics, sample_metrics

F, O, U = CellState.FREE, CellState.OCCUPIED, CellState.UNKNOWN


def _scene():
    """8 x 10 cells: building A (rows 1-2, cols 1-2) wholly unseen; building B (rows 5-6,
    cols 6-8) seen at cols 7-8 (the observed block: rows 4-7, cols 7-9); 68 unknown cells,
    6 of them occupied (A's 4, B's col-6 cells)."""
    truth = np.full((8, 10), F, np.uint8)
    truth[1:3, 1:3] = O
    truth[5:7, 6:9] = O
    obs = np.full(truth.shape, U, np.uint8)
    obs[4:8, 7:10] = truth[4:8, 7:10]
    s0 = np.zeros(truth.shape, np.float32)
    s0[1:3, 1:3] = 0.9  # places A (4 of 4 cells): a free-standing component, right
    s0[0:2, 8:10] = 0.8  # a blob on free ground, rows 0-1 (the observed block's neighbours
    #                       start at row 3): free-standing, wrong
    s0[5:7, 6] = 1.0  # completes B: touches observed cells, so not "drawn in unknown space"
    s0[6, 8] = 1.0  # an observed cell: never scored
    s1 = np.zeros(truth.shape, np.float32)
    s1[1, 1] = 0.6  # 1 of A's 4 cells: does not place A; a one-cell component on A, right
    s1[2, 2] = 0.5  # exactly 0.5 is not occupied
    return obs, truth, np.stack([s0, s1])


def test_two_samples_one_placing_the_unseen_building():
    obs, truth, samples = _scene()
    m = sample_metrics(samples, obs, truth)
    assert m["n_unknown"] == 68 and m["n_occupied_truth"] == 6
    # sample 0: 10 occupied unknown cells, 6 right; sample 1: 1, right -> tp 7, fp 4,
    # fn 2 * 6 - 7 = 5
    assert (m["tp_sample"], m["fp_sample"], m["fn_sample"]) == (7, 4, 5)
    assert m["iou_sample"] == pytest.approx(7 / 16)
    # one wholly unseen building (A), placed by sample 0 only
    assert m["n_unseen"] == 1
    assert m["unseen_recall_any"] == 1.0 and m["unseen_recall_sample"] == 0.5
    # drawn in unknown space: A's block and the blob (sample 0), A's cell (sample 1); right: 2
    assert (m["n_drawn_unseen"], m["n_drawn_right"]) == (3, 2)
    assert m["unseen_precision_sample"] == pytest.approx(2 / 3)
    # sample 1's cell lies inside sample 0's 10: they differ on 9 of the 68 unknown cells
    assert m["diversity"] == pytest.approx(9 / 68)
    assert m["occupied_share_sample"] == pytest.approx(11 / 136)
    assert m["occupied_share_truth"] == pytest.approx(6 / 68)


def test_at_least_half_places_and_is_right_and_touching_is_excluded():
    truth = np.full((6, 8), F, np.uint8)
    truth[1:3, 1:3] = O  # 4 cells, unseen
    obs = np.full(truth.shape, U, np.uint8)
    obs[5, 7] = F
    s = np.zeros(truth.shape, np.float32)
    s[1, 1:5] = 1.0  # 2 of the building's 4 cells (placed) + 2 free: half on it (right)
    s[4, 6] = 1.0  # next to the observed cell (5, 7): extends something seen, not counted
    m = sample_metrics(s, obs, truth)  # one [H, W] map = K 1
    assert m["n_placed"] == 1 and m["unseen_recall_any"] == 1.0
    assert (m["n_drawn_unseen"], m["n_drawn_right"]) == (1, 1)
    assert math.isnan(m["diversity"]) and m["n_pair_cells"] == 0  # K = 1
    # with one sample the per-sample IoU is the IoU of the mean
    assert m["iou_sample"] == prediction_metrics(s, obs, truth)["iou_occupied_unknown"]


def test_identical_samples_do_not_differ_and_k_samples_pool():
    obs, truth, samples = _scene()
    same = sample_metrics(np.stack([samples[0]] * 3), obs, truth)
    assert same["diversity"] == 0.0 and same["n_pair_cells"] == 3 * 68
    assert same["unseen_recall_sample"] == 1.0
    one = sample_metrics(samples[1], obs, truth)
    pooled = pool_sample_metrics([sample_metrics(samples, obs, truth), one])
    # placements 1 + 0 over (2 + 1) building-samples; drawn 3 + 1, right 2 + 1
    assert pooled["unseen_recall_sample"] == pytest.approx(1 / 3)
    assert pooled["unseen_recall_any"] == 0.5  # A placed in the first snapshot only
    assert pooled["unseen_precision_sample"] == pytest.approx(3 / 4)
    assert pooled["iou_sample"] == pytest.approx((7 + 1) / (16 + 1 + 0 + 5))


def test_labels_define_the_buildings_when_given():
    obs, truth, samples = _scene()
    labels = np.zeros(truth.shape, np.int32)
    labels[1:3, 1:3] = 1
    labels[1, 1] = 2  # the generator says A's corner cell is a building of its own
    labels[5:7, 6:9] = 3
    lab, n = building_labels(truth, labels)
    assert n == 3 and lab is not None
    m = sample_metrics(samples, obs, truth, labels)
    # unseen: 1 (3 cells; sample 0 places it) and 2 (1 cell; both samples place it)
    assert m["n_unseen"] == 2 and m["n_placed_any"] == 2 and m["n_placed"] == 3


def test_bad_input_is_refused():
    obs, truth, samples = _scene()
    with pytest.raises(InputError, match="samples must be"):
        sample_metrics(samples[:, :4], obs, truth)
    with pytest.raises(InputError, match="probabilities"):
        sample_metrics(samples * 3, obs, truth)
    with pytest.raises(InputError, match="differs"):
        sample_metrics(samples, obs[:4], truth)
