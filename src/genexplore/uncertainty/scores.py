"""How well a per-cell uncertainty signal points at the prediction's errors, and how well
calibrated the predicted occupancy probability is.

* **Uncertainty scores** (:func:`uncertainty_scores`): how well a per-cell signal ranks the
  cells the prediction gets wrong (AUROC and average precision, scikit-learn's
  ``roc_auc_score`` / ``average_precision_score``, over the cells of a mask); NaN when the
  mask holds only wrong or only right cells (a ranking needs both).
* **Calibration** (:func:`calibration`): the expected calibration error of the predicted
  occupancy probability over the cells of a mask (equal-width bins on [0, 1];
  ``ECE = sum_b n_b / N |mean predicted_b - observed frequency_b|``) and the reliability
  diagram's bins; per-bin sums are kept so results over many maps pool exactly
  (:func:`pool_calibration`).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from genexplore.core.errors import InputError
from genexplore.world.metrics import probability_map, safe_ratio


def _flat_mask(name: str, values, mask, shape=None) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(values)
    m = np.asarray(mask)
    if m.dtype != np.bool_:
        raise InputError(f"mask must be a boolean array, got dtype {m.dtype}")
    if v.shape != m.shape:
        raise InputError(f"{name} shape {v.shape} differs from mask shape {m.shape}")
    return v[m], m


def uncertainty_scores(signal, wrong, mask) -> dict[str, float]:
    """AUROC and average precision of ``signal`` as a detector of ``wrong`` over ``mask``.

    ``signal``: float ``[H, W]`` (higher = more likely wrong); ``wrong``: bool ``[H, W]`` (e.g.
    ``(p >= 0.5) != truth_occupied``); ``mask``: bool ``[H, W]``, the cells scored (e.g. the
    unknown observable cells).  Returns ``auroc``, ``average_precision`` (NaN when the mask
    holds no wrong or no right cell), ``n`` (cells scored), ``n_wrong`` and ``prevalence``
    (the AP of a random signal).
    """
    from sklearn.metrics import average_precision_score, roc_auc_score

    s, m = _flat_mask("signal", signal, mask)
    w, _ = _flat_mask("wrong", wrong, mask)
    if w.dtype != np.bool_:
        raise InputError(f"wrong must be a boolean array, got dtype {w.dtype}")
    s = s.astype(np.float64)
    if not np.isfinite(s).all():
        raise InputError("signal must be finite on the scored cells")
    n, n_wrong = int(s.size), int(np.count_nonzero(w))
    out = {"auroc": float("nan"), "average_precision": float("nan"), "n": n,
           "n_wrong": n_wrong, "prevalence": safe_ratio(n_wrong, n)}
    if 0 < n_wrong < n:
        out["auroc"] = float(roc_auc_score(w, s))
        out["average_precision"] = float(average_precision_score(w, s))
    return out


def calibration(prob, truth_occupied, mask, n_bins: int = 10) -> dict[str, object]:
    """Expected calibration error and reliability-diagram bins of ``prob`` over ``mask``.

    ``prob``: occupancy probability ``[H, W]`` (or ``[K, H, W]``, averaged);
    ``truth_occupied``: bool ``[H, W]``; ``mask``: bool ``[H, W]`` (e.g. the unknown cells).
    ``n_bins`` equal-width bins on [0, 1] (the last one closed).  Returns ``ece`` (NaN for an
    empty mask), ``n``, ``bin_edges`` ``[n_bins + 1]``, per bin ``counts``,
    ``mean_predicted`` and ``observed_frequency`` (NaN for an empty bin), and the sums
    ``sum_predicted`` / ``sum_occupied`` that :func:`pool_calibration` adds up.
    """
    from genexplore.core.config import check_int

    n_bins = check_int("n_bins", n_bins, 1, 10_000)
    m = np.asarray(mask)
    p = probability_map(prob, m.shape)
    pv, _ = _flat_mask("prob", p, m)
    t, _ = _flat_mask("truth_occupied", truth_occupied, m)
    if t.dtype != np.bool_:
        raise InputError(f"truth_occupied must be a boolean array, got dtype {t.dtype}")
    idx = np.minimum((pv * n_bins).astype(np.int64), n_bins - 1)
    counts = np.bincount(idx, minlength=n_bins)
    sums = np.bincount(idx, weights=pv, minlength=n_bins)
    occ = np.bincount(idx, weights=t.astype(np.float64), minlength=n_bins)
    return _calibration_from_sums(counts, sums, occ)


def _calibration_from_sums(counts, sums, occ) -> dict[str, object]:
    counts = np.asarray(counts, np.int64)
    n = int(counts.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_pred = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        freq = np.where(counts > 0, occ / np.maximum(counts, 1), np.nan)
    ece = float(np.abs(sums - occ).sum() / n) if n else float("nan")
    return {
        "ece": ece, "n": n, "bin_edges": np.linspace(0.0, 1.0, len(counts) + 1),
        "counts": counts, "mean_predicted": mean_pred, "observed_frequency": freq,
        "sum_predicted": np.asarray(sums, np.float64), "sum_occupied": np.asarray(occ, np.float64),
    }


def pool_calibration(results: Iterable[dict[str, object]]) -> dict[str, object]:
    """Pool :func:`calibration` results (one bin layout) by adding their per-bin sums."""
    results = list(results)
    if not results:
        raise InputError("pool_calibration needs at least one calibration result")
    sizes = {len(r["counts"]) for r in results}
    if len(sizes) != 1:
        raise InputError(f"calibration results have different bin counts: {sorted(sizes)}")
    return _calibration_from_sums(
        sum(np.asarray(r["counts"]) for r in results),
        sum(np.asarray(r["sum_predicted"]) for r in results),
        sum(np.asarray(r["sum_occupied"]) for r in results),
    )
