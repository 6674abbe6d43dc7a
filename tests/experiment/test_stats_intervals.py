"""Bootstrap intervals, found by mutation testing (``make mutate``): the documented method
(percentile, ``N_RESAMPLES`` resamples, the fixed ``BOOTSTRAP_SEED``), so a rebuilt table gives
the same intervals; and the paired comparison's interval is the one of the *median* difference,
not of the mean."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from genexplore.experiment.stats import BOOTSTRAP_SEED, N_RESAMPLES, bootstrap_interval, paired_statistics

# continuous values (no ties), so that another seed or method moves the interval's ends
X = np.random.default_rng(11).gamma(2.0, 30.0, 25)


def _scipy_percentile(values, statistic, seed=BOOTSTRAP_SEED, confidence=0.95):
    res = stats.bootstrap((values,), statistic, n_resamples=N_RESAMPLES, confidence_level=confidence,
                          method="percentile", rng=np.random.default_rng(seed))
    return res.confidence_interval.low, res.confidence_interval.high


def test_the_interval_is_the_seeded_percentile_bootstrap():
    lo, hi = bootstrap_interval(X)
    assert (lo, hi) == pytest.approx(_scipy_percentile(X, np.mean), rel=1e-12)
    assert lo < X.mean() < hi
    assert bootstrap_interval(X) == (lo, hi)  # the same every time
    assert bootstrap_interval(X, seed=1) != (lo, hi)
    assert bootstrap_interval(X, seed=1) == pytest.approx(_scipy_percentile(X, np.mean, seed=1), rel=1e-12)
    narrow = bootstrap_interval(X, confidence=0.5)
    assert narrow == pytest.approx(_scipy_percentile(X, np.mean, confidence=0.5), rel=1e-12)
    assert lo < narrow[0] < narrow[1] < hi


def test_degenerate_inputs():
    assert all(math.isnan(v) for v in bootstrap_interval([3.0]))
    assert all(math.isnan(v) for v in bootstrap_interval([np.nan, 2.0, np.inf]))  # one finite value
    assert bootstrap_interval([4.0, 4.0, 4.0, np.nan]) == (4.0, 4.0)
    two = bootstrap_interval([1.0, 3.0])  # two values are enough
    assert not math.isnan(two[0]) and 1.0 <= two[0] <= two[1] <= 3.0


def test_the_paired_interval_is_the_median_differences():
    # differences with a long tail: their mean (pulled up by the tail) lies far from their
    # median, and so does the mean's interval
    d = np.concatenate([np.linspace(-5.0, 5.0, 15), [200.0, 300.0, 400.0]])
    b = np.full(d.size, 100.0)
    r = paired_statistics(b + d, b)
    want = bootstrap_interval(d, np.median)
    assert (r["median_diff_lo_s"], r["median_diff_hi_s"]) == pytest.approx(want, abs=1e-9)
    assert r["median_diff_lo_s"] <= r["median_diff_s"] <= r["median_diff_hi_s"]
    _, mean_hi = bootstrap_interval(d, np.mean)
    assert r["median_diff_hi_s"] < 10.0 < mean_hi  # the mean's interval reaches far up the tail
