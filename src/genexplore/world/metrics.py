"""Map-quality metrics: exploration progress over time and predictor evaluation.

Definitions (``docs/conventions.md``, "Coverage and accuracy"; tested in
``tests/test_metrics.py``):

* **Explored fraction** is the fraction of the *observable* cells (free cells and occupied
  cells 8-adjacent to a free cell, :func:`genexplore.world.grid.observable_mask`) that are known.
  The fraction of all cells known is reported beside it.
* **The predicted map** is the observed map with its unknown cells filled by the prediction
  (occupied where the predicted probability is > 0.5).  Known cells always come from the
  observation, so a predictor is judged only on what it had to guess.  A ``[K, H, W]`` stack
  of samples is first averaged (a majority vote).
* **Accuracy** is the fraction of cells whose occupied/not-occupied state matches the truth
  (truth cells other than occupied count as free), over the observable cells and over all
  cells.
* **Observed-only accuracy** (the paper's map without prediction) scores known cells against
  the truth and counts each unknown cell as a 50 % guess, over the same cells.
* **Predictor metrics** (:func:`prediction_metrics`): accuracy over all cells and over the
  unknown cells; IoU and F1 of the occupied class among the unknown cells and over all cells;
  the recall of buildings with no observed cell at all (a building is *found* when more
  than half of its cells are predicted occupied); and, for the buildings with at least one
  observed cell ("partly seen"), the recall of their unknown cells (*completion recall*) and
  the share of all occupied unknown cells that lie in them (*completion ceiling*: the
  occupied IoU among unknown cells of a predictor that completes every partly seen building
  exactly and predicts nothing else; a property of the snapshots, the same for every model).
  Raw counts are returned beside every ratio so results over many snapshots can be pooled
  (:func:`pool_prediction_metrics`);
  a ratio whose denominator is 0 is NaN.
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
from numba import njit
from scipy import ndimage

from genexplore.core.errors import InputError
from genexplore.world.grid import OCCUPIED, UNKNOWN, OccupancyGrid, _check_cells, coverage


def _cells(name: str, cells) -> np.ndarray:
    arr = cells.cells if isinstance(cells, OccupancyGrid) else cells
    return _check_cells(arr, name)


def _prob(pred_prob, shape: tuple[int, int]) -> np.ndarray:
    p = np.asarray(pred_prob, dtype=np.float64)
    if p.ndim == 3:
        p = p.mean(axis=0)
    if p.shape != shape:
        raise InputError(f"pred_prob must be [H, W] or [K, H, W] with (H, W) = {shape}, got {np.shape(pred_prob)}")
    if not np.all((p >= 0) & (p <= 1)):
        raise InputError("pred_prob must hold occupancy probabilities in [0, 1]")
    return p


def predicted_occupied(pred_prob, observed_cells) -> np.ndarray:
    """Boolean occupied map: known cells from the observation, unknown ones from ``pred_prob > 0.5``."""
    obs = _cells("observed_cells", observed_cells)
    p = _prob(pred_prob, obs.shape)
    return np.where(obs == UNKNOWN, p > 0.5, obs == OCCUPIED)


def _ratio(num: float, den: float) -> float:
    return float(num) / float(den) if den else float("nan")


def accuracy(pred_occupied: np.ndarray, truth_cells, within: np.ndarray | None = None) -> float:
    """Fraction of cells (of ``within``, if given) where ``pred_occupied`` matches the truth."""
    truth = _cells("truth_cells", truth_cells)
    correct = np.asarray(pred_occupied, dtype=bool) == (truth == OCCUPIED)
    if within is None:
        return float(correct.mean())
    return _ratio(np.count_nonzero(correct & within), np.count_nonzero(within))


def observed_only_accuracy(observed_cells, truth_cells, within: np.ndarray | None = None) -> float:
    """Accuracy of the observed map alone, each unknown cell counting as half right."""
    obs = _cells("observed_cells", observed_cells)
    truth = _cells("truth_cells", truth_cells)
    known = obs != UNKNOWN
    score = np.where(known, ((obs == OCCUPIED) == (truth == OCCUPIED)).astype(np.float64), 0.5)
    if within is None:
        return float(score.mean())
    n = np.count_nonzero(within)
    return _ratio(score[within].sum(), n)


@njit(cache=True)
def _metric_counts(obs, truth, observable, inside, prob, has_prob):  # fmt: skip
    """One pass over the map: the counts behind :func:`exploration_metrics`.

    Returns int64 ``[12]``: over the observable cells (0-4) and the cells ``inside`` (5-9)
    the cells, the known cells, the known cells right, the unknown cells, and the cells the
    predicted map gets right; then 10: probabilities outside [0, 1] (or NaN), 11: unused."""
    out = np.zeros(12, dtype=np.int64)
    h, w = obs.shape
    for r in range(h):
        for c in range(w):
            o = obs[r, c]
            t_occ = truth[r, c] == 2
            known = o != 0
            o_occ = o == 2
            if known:
                pred_occ = o_occ
            else:
                pred_occ = False
                if has_prob:
                    p = prob[r, c]
                    pred_occ = p > 0.5
            if has_prob:
                p = prob[r, c]
                if not (p >= 0.0 and p <= 1.0):
                    out[10] += 1
            for base in (0, 5):
                if base == 0:
                    inmask = observable[r, c]
                else:
                    inmask = inside[r, c]
                if inmask:
                    out[base] += 1
                    if known:
                        out[base + 1] += 1
                        if o_occ == t_occ:
                            out[base + 2] += 1
                    else:
                        out[base + 3] += 1
                    if pred_occ == t_occ:
                        out[base + 4] += 1
    return out


def exploration_metrics(observed_cells, truth_cells, observable: np.ndarray, pred_prob=None, *,
                        inside: np.ndarray | None = None) -> dict[str, float]:
    """The quantities logged over a mission at one instant.

    ``observable`` is :func:`genexplore.world.grid.observable_mask` of the truth (computed once per
    trial).  Without a prediction (``pred_prob=None``) the predicted-map accuracies are NaN.
    The keys are the trial log's column names (:data:`genexplore.mission.SERIES_COLUMNS`):
    ``explored`` (share of the observable cells known), ``known_all``, ``obs_acc_*``
    (observed-only accuracy, unknown cells counted as a 50 % guess) and ``pred_acc_*``
    (predicted-map accuracy), each over the observable cells and over all cells, or over the
    cells of ``inside`` when it is given (a map whose unmapped surroundings are outside the
    world).  The figures are the ones :func:`coverage`, :func:`observed_only_accuracy` and
    :func:`accuracy` give, computed from the counts of one pass over the map (each is a ratio of
    whole numbers, or of half-whole ones, so the same floats come out).
    """
    obs = _cells("observed_cells", observed_cells)
    truth = _cells("truth_cells", truth_cells)
    if obs.shape != truth.shape or observable.shape != truth.shape:
        raise InputError(
            f"observed {obs.shape}, truth {truth.shape} and observable {observable.shape} shapes differ"
        )
    if inside is not None and np.shape(inside) != truth.shape:
        raise InputError(f"inside {np.shape(inside)} and truth {truth.shape} shapes differ")
    if pred_prob is None:
        prob, has_prob = np.zeros((1, 1)), False
    else:
        prob = np.asarray(pred_prob)
        if prob.ndim == 3 or prob.dtype not in (np.float32, np.float64):
            prob = np.asarray(pred_prob, dtype=np.float64)
            if prob.ndim == 3:
                prob = prob.mean(axis=0)
        if prob.shape != obs.shape:
            raise InputError(f"pred_prob must be [H, W] or [K, H, W] with (H, W) = {obs.shape}, "
                             f"got {np.shape(pred_prob)}")
        has_prob = True
    all_cells = inside is None
    within = np.ones((1, 1), dtype=bool) if all_cells else np.asarray(inside, dtype=bool)
    n = _metric_counts(obs, truth, np.asarray(observable, dtype=bool),
                       np.broadcast_to(within, obs.shape), prob, has_prob)
    if n[10]:
        raise InputError("pred_prob must hold occupancy probabilities in [0, 1]")
    # unknown cells score one half: the sum is a whole number of halves, exact in float64
    score_obs, score_in = n[2] + 0.5 * n[3], n[7] + 0.5 * n[8]
    out = {
        "explored": 1.0 if n[0] == 0 else float(int(n[1]) / int(n[0])),
        "known_all": float(int(n[6]) / (obs.size if all_cells else max(int(n[5]), 1))),
        "obs_acc_observable": _ratio(score_obs, n[0]),
        "obs_acc_all": float(score_in / obs.size) if all_cells else _ratio(score_in, n[5]),
        "pred_acc_observable": float("nan"),
        "pred_acc_all": float("nan"),
    }
    if has_prob:
        out["pred_acc_observable"] = _ratio(n[4], n[0])
        out["pred_acc_all"] = float(int(n[9]) / obs.size) if all_cells else _ratio(n[9], n[5])
    return out


def _confusion(pred: np.ndarray, true: np.ndarray) -> tuple[int, int, int, int]:
    tp = int(np.count_nonzero(pred & true))
    fp = int(np.count_nonzero(pred & ~true))
    fn = int(np.count_nonzero(~pred & true))
    tn = int(pred.size - tp - fp - fn)
    return tp, fp, fn, tn


def _ratios(counts: dict[str, float]) -> dict[str, float]:
    out = {}
    for part in ("unknown", "all"):
        tp, fp, fn, tn = (counts[f"{k}_{part}"] for k in ("tp", "fp", "fn", "tn"))
        out[f"accuracy_{part}"] = _ratio(tp + tn, tp + fp + fn + tn)
        out[f"iou_occupied_{part}"] = _ratio(tp, tp + fp + fn)
        out[f"f1_occupied_{part}"] = _ratio(2 * tp, 2 * tp + fp + fn)
    out["unseen_building_recall"] = _ratio(counts["n_found"], counts["n_unseen_buildings"])
    out["completion_recall"] = _ratio(counts["tp_partly_seen"], counts["n_partly_seen_unknown"])
    out["completion_ceiling"] = _ratio(counts["n_partly_seen_unknown"],
                                       counts["tp_unknown"] + counts["fn_unknown"])
    return out


def prediction_metrics(pred_prob, observed_cells, truth_cells, labels: np.ndarray | None = None) -> dict[str, float]:
    """Quality of one predicted map against the truth (see the module docstring).

    ``labels`` is an integer ``[H, W]`` map of buildings (0 = no building, ``k > 0`` = the
    cells of building ``k``), as the map generator draws them; without it buildings are the
    8-connected components of the truth's occupied cells.  Returns the ratios and the counts
    (``tp/fp/fn/tn_unknown``, ``tp/fp/fn/tn_all``, ``n_unseen_buildings``, ``n_found``,
    ``n_partly_seen_unknown``: occupied unknown cells of partly seen buildings, and
    ``tp_partly_seen``: those of them predicted occupied).  An occupied cell outside every
    building (label 0) belongs to no building and so never counts as partly seen.
    """
    obs = _cells("observed_cells", observed_cells)
    truth = _cells("truth_cells", truth_cells)
    if obs.shape != truth.shape:
        raise InputError(f"observed_cells shape {obs.shape} differs from truth_cells shape {truth.shape}")
    occ = predicted_occupied(pred_prob, obs)
    true_occ = truth == OCCUPIED
    unknown = obs == UNKNOWN
    counts: dict[str, float] = {}
    for part, mask in (("unknown", unknown), ("all", None)):
        p, t = (occ, true_occ) if mask is None else (occ[mask], true_occ[mask])
        for key, value in zip(("tp", "fp", "fn", "tn"), _confusion(p, t)):
            counts[f"{key}_{part}"] = value
    if labels is None:
        lab, n = ndimage.label(true_occ, ndimage.generate_binary_structure(2, 2))
    else:
        lab = np.asarray(labels)
        if lab.shape != truth.shape or not np.issubdtype(lab.dtype, np.integer) or (lab.size and lab.min() < 0):
            raise InputError(f"labels must be a non-negative integer [H, W] map of shape {truth.shape}")
        n = int(lab.max()) if lab.size else 0
    flat = lab.ravel()
    size = np.bincount(flat, minlength=n + 1)
    seen = np.bincount(flat, weights=(~unknown).ravel(), minlength=n + 1)
    hit = np.bincount(flat, weights=occ.ravel(), minlength=n + 1)
    unseen = (size > 0) & (seen == 0)
    unseen[0] = False
    found = unseen & (hit > 0.5 * size)
    counts["n_unseen_buildings"] = int(unseen.sum())
    counts["n_found"] = int(found.sum())
    partly = seen > 0
    partly[0] = False  # label 0 is the ground, not a building
    partly_unknown = partly[lab] & unknown & true_occ
    counts["n_partly_seen_unknown"] = int(partly_unknown.sum())
    counts["tp_partly_seen"] = int((partly_unknown & occ).sum())
    counts["n_unknown"] = int(unknown.sum())
    return {**_ratios(counts), **counts}


def pool_prediction_metrics(rows: Iterable[dict[str, float]]) -> dict[str, float]:
    """Pool :func:`prediction_metrics` results: sum the counts, recompute the ratios from them."""
    keys = [f"{k}_{p}" for p in ("unknown", "all") for k in ("tp", "fp", "fn", "tn")]
    keys += ["n_unseen_buildings", "n_found", "n_unknown", "n_partly_seen_unknown",
             "tp_partly_seen"]
    total = {k: 0 for k in keys}
    n_rows = 0
    for row in rows:
        n_rows += 1
        for k in keys:
            total[k] += int(row[k])
    return {**_ratios(total), **total, "n_snapshots": n_rows}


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
           "n_wrong": n_wrong, "prevalence": _ratio(n_wrong, n)}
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
    p = _prob(prob, m.shape)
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
