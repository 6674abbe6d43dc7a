"""Calibration error with bins whose errors have opposite signs: ECE adds the *absolute*
per-bin gaps ``|sum predicted_b - sum occupied_b| / N``, so an under-confident bin and an
over-confident one never cancel (nor do they when results are pooled)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from genexplore.uncertainty.scores import calibration, pool_calibration


def _opposite_bins():
    # bin 2: 0.2 on four occupied cells (under-confident, gap -0.8 each);
    # bin 8: 0.8 on four free cells (over-confident, gap +0.8 each): signed sums cancel exactly
    prob = np.array([0.2] * 4 + [0.8] * 4)
    truth = np.array([True] * 4 + [False] * 4)
    return prob, truth


def test_opposite_bin_errors_add_up_instead_of_cancelling():
    prob, truth = _opposite_bins()
    c = calibration(prob, truth, np.ones(8, bool), n_bins=10)
    assert c["counts"].tolist() == [0, 0, 4, 0, 0, 0, 0, 0, 4, 0]
    assert c["mean_predicted"][2] == pytest.approx(0.2) and c["observed_frequency"][2] == 1.0
    assert c["mean_predicted"][8] == pytest.approx(0.8) and c["observed_frequency"][8] == 0.0
    # |0.2 - 1| * 4/8 + |0.8 - 0| * 4/8
    assert c["ece"] == pytest.approx(0.8)
    # the signed gaps of the two bins cancel: a signed sum would report a perfect 0
    assert float(np.sum(c["sum_predicted"] - c["sum_occupied"])) == pytest.approx(0.0, abs=1e-12)


def test_unequal_opposite_bins_weigh_by_their_counts():
    # bin 1: 0.1 on three cells of which two are occupied (gap 0.3 - 2 = -1.7);
    # bin 9: 0.9 on one free cell (gap +0.9); bin 5: 0.5 on two cells, one occupied (gap 0)
    prob = np.array([0.1, 0.1, 0.1, 0.9, 0.5, 0.5])
    truth = np.array([True, True, False, False, True, False])
    c = calibration(prob, truth, np.ones(6, bool))
    want = (abs(0.3 - 2) + abs(0.9 - 0) + abs(1.0 - 1)) / 6
    assert math.isclose(c["ece"], want)
    signed = abs(0.3 - 2 + 0.9 + 0.0) / 6
    assert not math.isclose(c["ece"], signed)  # the signed sum gives 0.1333, not 0.4333
    # ECE is the count-weighted mean of |mean predicted - observed frequency|
    filled = c["counts"] > 0
    weighted = np.sum(c["counts"][filled] * np.abs(c["mean_predicted"][filled] - c["observed_frequency"][filled]))
    assert math.isclose(c["ece"], weighted / c["n"])


def test_pooling_keeps_opposite_signs_apart():
    # one map over-confident, the other under-confident in the same bin: pooled, the bin's
    # gaps do cancel (the bin is calibrated over both maps); in two bins they must not
    prob, truth = _opposite_bins()
    first = calibration(prob, truth, np.array([True] * 4 + [False] * 4))
    second = calibration(prob, truth, np.array([False] * 4 + [True] * 4))
    assert first["ece"] == pytest.approx(0.8) and second["ece"] == pytest.approx(0.8)
    pooled = pool_calibration([first, second])
    assert pooled["ece"] == pytest.approx(0.8) and pooled["n"] == 8
    same_bin = calibration(np.full(2, 0.5), np.array([True, False]), np.ones(2, bool))
    assert same_bin["ece"] == pytest.approx(0.0)
