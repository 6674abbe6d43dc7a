"""Paired threshold statistics and the censored quantile of the team-size tables."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from genexplore.experiment.stats import censored_quantile, paired_statistics

A = np.array([210.0, 250.0, 190.0, 300.0, 240.0, 260.0, 230.0, 280.0])
B = np.array([150.0, 170.0, 200.0, 180.0, 160.0, 175.0, 140.0, 190.0])


def test_paired_statistics_match_scipy_on_a_known_vector():
    r = paired_statistics(A, B)
    d = A - B
    assert r["n"] == 8 and r["towns"] == 8 and r["censored_a"] == r["censored_b"] == 0
    assert r["wilcoxon_p"] == pytest.approx(stats.wilcoxon(d, alternative="two-sided").pvalue)
    assert r["median_diff_s"] == pytest.approx(np.median(d)) and r["mean_diff_s"] == pytest.approx(d.mean())
    assert r["ratio_of_medians"] == pytest.approx(np.median(A) / np.median(B))
    assert r["median_diff_lo_s"] <= r["median_diff_s"] <= r["median_diff_hi_s"]
    again = paired_statistics(A, B)
    assert (again["median_diff_lo_s"], again["median_diff_hi_s"]) == (r["median_diff_lo_s"], r["median_diff_hi_s"])


def test_wilcoxon_exact_known_answer():
    # 6 positive distinct differences: the exact two-sided p is 2 / 2**6
    r = paired_statistics([11.0, 12.0, 13.0, 14.0, 15.0, 16.0], [10.0, 10.0, 10.0, 10.0, 10.0, 10.0])
    assert r["wilcoxon_p"] == pytest.approx(2 / 64)
    assert r["median_diff_s"] == pytest.approx(3.5)


def test_censored_towns_are_counted_and_left_out():
    a, b = A.copy(), B.copy()
    a[[0, 3]] = np.nan  # a never reached it in towns 0 and 3
    b[[3, 5]] = np.nan  # b never in towns 3 and 5
    r = paired_statistics(a, b)
    keep = np.array([1, 2, 4, 6, 7])
    assert (r["n"], r["towns"], r["censored_a"], r["censored_b"]) == (5, 8, 2, 2)
    assert r["median_diff_s"] == pytest.approx(np.median(A[keep] - B[keep]))
    assert r["median_a_s"] == pytest.approx(np.median(A[keep]))
    assert math.isnan(r["wilcoxon_p"]) and r["wilcoxon_note"] == "n < 6"  # 5 paired towns


def test_no_p_value_without_differences():
    r = paired_statistics(A, A)
    assert math.isnan(r["wilcoxon_p"]) and r["wilcoxon_note"] == "all differences 0"
    assert r["ratio_of_medians"] == pytest.approx(1.0)
    zero = paired_statistics([0.0] * 6, [0.0] * 6)
    assert math.isnan(zero["ratio_of_medians"])  # 0 / 0
    empty = paired_statistics([math.nan] * 3, [1.0] * 3)
    assert empty["n"] == 0 and empty["censored_a"] == 3 and math.isnan(empty["median_diff_s"])
    with pytest.raises(ValueError, match="paired times"):
        paired_statistics([1.0, 2.0], [1.0])


def test_never_reached_trials_count_as_later_than_all():
    t = np.array([10.0, 20.0, np.nan])
    assert censored_quantile(t, 0.5) == 20.0  # not the median of the two that reached (15)
    assert censored_quantile(t, 0.75) == math.inf
    assert censored_quantile(np.array([np.nan, np.nan, 5.0]), 0.5) == math.inf
