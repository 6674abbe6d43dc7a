"""Statistics of the experiment: bootstrap intervals, how trials pair across settings, the
paired comparison of two settings' times and quantiles of times some trials never reached.

Shared by the threshold and team-size tables (:mod:`genexplore.experiment.tables`) and the
uncertainty tables (:mod:`genexplore.experiment.uncertainty`), so neither imports the other.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from genexplore.core.errors import InputError

#: Seed of the bootstrap generator (fixed: a rebuild of the tables gives the same intervals).
BOOTSTRAP_SEED = 0
N_RESAMPLES = 9999


def trial_index(log: Any, position: int) -> int:
    """The experiment's trial index of ``log``: the last part of its town seed ``(seed, i)``
    (so trials pair across settings even when one of them is missing a trial), else
    ``position``."""
    seed = ((getattr(log, "meta", None) or {}).get("town") or {}).get("seed")
    if isinstance(seed, (list, tuple)) and len(seed) == 2 and isinstance(seed[-1], int):
        return int(seed[-1])
    return int(position)


def bootstrap_interval(values, statistic: Callable[[np.ndarray], float] = np.mean, *,
                       seed: int = BOOTSTRAP_SEED, confidence: float = 0.95,
                       n_resamples: int = N_RESAMPLES) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of ``statistic`` over ``values`` (NaNs dropped;
    ``(nan, nan)`` for fewer than 2 values).  Percentile rather than BCa: BCa is undefined when
    every resample gives the same value, which a handful of tied trial times often do."""
    from scipy.stats import bootstrap

    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return math.nan, math.nan
    if np.all(v == v[0]):
        return float(statistic(v)), float(statistic(v))
    res = bootstrap((v,), lambda x, axis=-1: statistic(x, axis=axis), n_resamples=n_resamples,
                    confidence_level=confidence, method="percentile", vectorized=True,
                    rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


#: Fewest paired towns for a Wilcoxon p-value: with 5 the exact two-sided test cannot go
#: below 0.0625 whatever the data, so a p-value would only look like evidence.
MIN_PAIRED = 6


def paired_statistics(times_a, times_b) -> dict[str, float | int | str]:
    """Paired comparison of two rewards' times to reach one threshold, town by town.

    ``times_a[i]`` and ``times_b[i]`` are the times of the same town (NaN: never reached, i.e.
    censored at the trial's end).  A town censored in either reward is left out of the
    comparison and counted (``censored_a`` / ``censored_b``; a town censored in both counts in
    both).  Over the ``n`` towns both reached: the median of the differences ``a - b`` (> 0:
    ``b`` was sooner) with a 95 % percentile-bootstrap interval of that median
    (:func:`bootstrap_interval`, fixed seed), their mean, the two-sided
    Wilcoxon signed-rank p-value (``scipy.stats.wilcoxon``, zero differences dropped as in its
    default ``zero_method="wilcox"``; NaN with ``wilcoxon_note`` when ``n <`` :data:`MIN_PAIRED`
    or every difference is 0) and the ratio of the medians ``median(a) / median(b)`` over the
    same towns (> 1: ``b`` was sooner; NaN when ``median(b)`` is 0).
    """
    from scipy.stats import wilcoxon

    a = np.asarray(times_a, dtype=np.float64)
    b = np.asarray(times_b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise InputError(f"paired times must be two 1-D arrays of one length, got {a.shape} and {b.shape}")
    both = np.isfinite(a) & np.isfinite(b)
    d = a[both] - b[both]
    n = int(both.sum())
    out: dict[str, float | int | str] = {
        "towns": int(a.size), "n": n,
        "censored_a": int(np.count_nonzero(~np.isfinite(a))),
        "censored_b": int(np.count_nonzero(~np.isfinite(b))),
        "median_a_s": float(np.median(a[both])) if n else math.nan,
        "median_b_s": float(np.median(b[both])) if n else math.nan,
        "median_diff_s": float(np.median(d)) if n else math.nan,
        "median_diff_lo_s": math.nan, "median_diff_hi_s": math.nan,
        "mean_diff_s": float(d.mean()) if n else math.nan,
        "wilcoxon_p": math.nan, "wilcoxon_note": "", "ratio_of_medians": math.nan,
    }
    out["median_diff_lo_s"], out["median_diff_hi_s"] = bootstrap_interval(d, np.median)
    if n and out["median_b_s"] > 0:
        out["ratio_of_medians"] = float(out["median_a_s"] / out["median_b_s"])
    if n < MIN_PAIRED:
        out["wilcoxon_note"] = f"n < {MIN_PAIRED}"
    elif not np.any(d):
        out["wilcoxon_note"] = "all differences 0"
    else:
        out["wilcoxon_p"] = float(wilcoxon(d, alternative="two-sided").pvalue)
    return out


def censored_quantile(times: np.ndarray, q: float) -> float:
    """The ``q`` quantile of times where NaN (never reached) counts as later than any time:
    an actual sample (``inverted_cdf``), +inf when it falls among the trials that never
    reached; so a median is 'not reached' rather than the median of the lucky trials."""
    t = np.where(np.isfinite(times), times, np.inf)
    return float(np.quantile(t, q, method="inverted_cdf"))

