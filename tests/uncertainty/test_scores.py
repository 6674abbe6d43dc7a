"""Uncertainty scores (AUROC / AP of wrong cells) and calibration (ECE, reliability bins)."""

import math

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.uncertainty.scores import calibration, pool_calibration, uncertainty_scores


def test_uncertainty_scores_hand_computed():
    signal = np.array([[0.1, 0.4], [0.35, 0.8]])
    wrong = np.array([[False, False], [True, True]])
    mask = np.ones((2, 2), bool)
    r = uncertainty_scores(signal, wrong, mask)
    # pairs (wrong, right): 0.35 > 0.1, 0.35 < 0.4, 0.8 > 0.1, 0.8 > 0.4 -> 3 of 4
    assert math.isclose(r["auroc"], 0.75)
    # ranked 0.8 (wrong), 0.4, 0.35 (wrong), 0.1: precision 1 at recall .5, 2/3 at recall 1
    assert math.isclose(r["average_precision"], 0.5 * 1 + 0.5 * 2 / 3)
    assert (r["n"], r["n_wrong"], r["prevalence"]) == (4, 2, 0.5)
    # the mask drops a cell: 0.4 (right) gone, both wrong cells beat the remaining right one
    mask[0, 1] = False
    assert uncertainty_scores(signal, wrong, mask)["auroc"] == 1.0
    # a tie counts half; an inverted signal scores 1 - AUROC
    assert uncertainty_scores(np.array([0.5, 0.5]), np.array([True, False]),
                              np.array([True, True]))["auroc"] == 0.5
    assert math.isclose(uncertainty_scores(-signal, wrong, np.ones((2, 2), bool))["auroc"], 0.25)


def test_uncertainty_scores_nan_when_a_class_is_empty_and_checks_inputs():
    s = np.array([0.2, 0.9])
    for wrong in (np.array([True, True]), np.array([False, False])):
        r = uncertainty_scores(s, wrong, np.array([True, True]))
        assert math.isnan(r["auroc"]) and math.isnan(r["average_precision"])
    assert uncertainty_scores(s, np.array([True, False]), np.array([False, False]))["n"] == 0
    with pytest.raises(InputError, match="mask"):
        uncertainty_scores(s, np.array([True, False]), np.array([1, 1]))
    with pytest.raises(InputError, match="shape"):
        uncertainty_scores(s, np.array([True]), np.array([True, True]))


def test_calibration_perfect_is_zero_and_bins_are_right():
    prob = np.array([0.25] * 4 + [0.75] * 4)
    truth = np.array([True, False, False, False, True, True, True, False])
    c = calibration(prob, truth, np.ones(8, bool), n_bins=10)
    assert math.isclose(c["ece"], 0.0, abs_tol=1e-12)
    assert c["counts"].tolist() == [0, 0, 4, 0, 0, 0, 0, 4, 0, 0]
    assert math.isclose(c["mean_predicted"][2], 0.25) and math.isclose(c["observed_frequency"][7], 0.75)
    assert np.isnan(c["mean_predicted"][0]) and c["n"] == 8
    assert len(c["bin_edges"]) == 11


def test_calibration_known_miscalibration_and_pooling():
    # overconfident: 0.9 on cells half occupied -> ECE 0.4
    c = calibration(np.full(4, 0.9), np.array([True, False, True, False]), np.ones(4, bool))
    assert math.isclose(c["ece"], 0.4)
    # two bins: 0.1 on two free cells (gap .1), 0.8 on one occupied + one free (gap .3)
    prob = np.array([0.1, 0.1, 0.8, 0.8])
    truth = np.array([False, False, True, False])
    full = calibration(prob, truth, np.ones(4, bool))
    assert math.isclose(full["ece"], 0.5 * 0.1 + 0.5 * 0.3)
    # p = 1 falls in the last bin; K samples are averaged; a mask restricts the cells
    c1 = calibration(np.array([[1.0, 0.0]]), np.array([[True, True]]), np.array([[True, False]]))
    assert c1["counts"][-1] == 1 and c1["ece"] == 0.0
    assert math.isclose(calibration(np.array([[[0.8]], [[0.6]]]), np.array([[True]]),
                                    np.array([[True]]))["ece"], 0.3)
    halves = [calibration(prob, truth, np.array([True, False, True, False])),
              calibration(prob, truth, np.array([False, True, False, True]))]
    pooled = pool_calibration(halves)
    assert math.isclose(pooled["ece"], full["ece"]) and pooled["n"] == 4
    assert math.isnan(calibration(prob, truth, np.zeros(4, bool))["ece"])
    with pytest.raises(InputError, match="n_bins"):
        calibration(prob, truth, np.ones(4, bool), n_bins=0)
