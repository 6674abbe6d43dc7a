"""Statistics of the experiment: bootstrap intervals and how trials pair across settings.

Shared by the threshold tables (:mod:`genexplore.experiment.figures`) and the uncertainty
tables (:mod:`genexplore.experiment.uncertainty`), so neither imports the other.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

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
