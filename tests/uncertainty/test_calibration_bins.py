"""The reliability diagram's bins, found by mutation testing (``make mutate``): ten equal-width
bins by default with their edges, the last one closed (p = 1 lands in it, never in an extra
bin), NaN mean and frequency for an empty bin, exact values for a bin of one cell."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.uncertainty.scores import calibration


def test_ten_bins_by_default_with_p_one_in_the_last():
    prob = np.array([0.0, 0.05, 0.1, 0.95, 1.0, 1.0])
    truth = np.array([False, False, True, True, True, False])
    c = calibration(prob, truth, np.ones(6, bool))
    assert len(c["counts"]) == len(c["mean_predicted"]) == len(c["observed_frequency"]) == 10
    np.testing.assert_allclose(c["bin_edges"], np.linspace(0.0, 1.0, 11))
    assert c["counts"].tolist() == [2, 1, 0, 0, 0, 0, 0, 0, 0, 3]
    assert c["mean_predicted"][9] == pytest.approx((0.95 + 1.0 + 1.0) / 3)
    assert c["observed_frequency"][9] == pytest.approx(2 / 3)
    # bin 1 holds one cell: its mean and frequency are that cell's
    assert c["mean_predicted"][1] == pytest.approx(0.1) and c["observed_frequency"][1] == 1.0
    # empty bins: NaN, not 0
    empty = c["counts"] == 0
    assert np.isnan(c["mean_predicted"][empty]).all() and np.isnan(c["observed_frequency"][empty]).all()
    assert c["sum_predicted"].dtype == np.float64 and c["sum_occupied"].dtype == np.float64
    assert c["sum_occupied"].tolist() == [0, 1, 0, 0, 0, 0, 0, 0, 0, 2]


@pytest.mark.parametrize("n_bins", [1, 4, 7])
def test_other_bin_counts_keep_p_one_in_the_last(n_bins):
    prob = np.array([0.0, 0.5, 1.0, 1.0])
    c = calibration(prob, np.array([False, True, True, True]), np.ones(4, bool), n_bins=n_bins)
    assert len(c["counts"]) == n_bins and c["counts"].sum() == 4
    assert c["counts"][-1] == (4 if n_bins == 1 else 2)  # both p = 1 (and, with one bin, all)
    np.testing.assert_allclose(c["bin_edges"], np.linspace(0.0, 1.0, n_bins + 1))
