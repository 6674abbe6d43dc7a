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

How well an uncertainty signal points at the errors, and calibration, are in
:mod:`genexplore.uncertainty.scores`.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numba import njit
from scipy import ndimage

from genexplore.core.errors import InputError
from genexplore.world.grid import OCCUPIED, UNKNOWN, OccupancyGrid, _check_cells


def _cells(name: str, cells) -> np.ndarray:
    arr = cells.cells if isinstance(cells, OccupancyGrid) else cells
    return _check_cells(arr, name)


def probability_map(pred_prob, shape: tuple[int, int]) -> np.ndarray:
    """``pred_prob`` as float64 ``[H, W]`` (a ``[K, H, W]`` stack averaged), checked against ``shape`` and [0, 1]."""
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
    p = probability_map(pred_prob, obs.shape)
    return np.where(obs == UNKNOWN, p > 0.5, obs == OCCUPIED)


def safe_ratio(num: float, den: float) -> float:
    """``num / den``, NaN when ``den`` is 0."""
    return float(num) / float(den) if den else float("nan")


def accuracy(pred_occupied: np.ndarray, truth_cells, within: np.ndarray | None = None) -> float:
    """Fraction of cells (of ``within``, if given) where ``pred_occupied`` matches the truth."""
    truth = _cells("truth_cells", truth_cells)
    correct = np.asarray(pred_occupied, dtype=bool) == (truth == OCCUPIED)
    if within is None:
        return float(correct.mean())
    return safe_ratio(np.count_nonzero(correct & within), np.count_nonzero(within))


def observed_only_accuracy(observed_cells, truth_cells, within: np.ndarray | None = None) -> float:
    """Accuracy of the observed map alone, each unknown cell counting as half right."""
    obs = _cells("observed_cells", observed_cells)
    truth = _cells("truth_cells", truth_cells)
    known = obs != UNKNOWN
    score = np.where(known, ((obs == OCCUPIED) == (truth == OCCUPIED)).astype(np.float64), 0.5)
    if within is None:
        return float(score.mean())
    n = np.count_nonzero(within)
    return safe_ratio(score[within].sum(), n)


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
        "obs_acc_observable": safe_ratio(score_obs, n[0]),
        "obs_acc_all": float(score_in / obs.size) if all_cells else safe_ratio(score_in, n[5]),
        "pred_acc_observable": float("nan"),
        "pred_acc_all": float("nan"),
    }
    if has_prob:
        out["pred_acc_observable"] = safe_ratio(n[4], n[0])
        out["pred_acc_all"] = float(int(n[9]) / obs.size) if all_cells else safe_ratio(n[9], n[5])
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
        out[f"accuracy_{part}"] = safe_ratio(tp + tn, tp + fp + fn + tn)
        out[f"iou_occupied_{part}"] = safe_ratio(tp, tp + fp + fn)
        out[f"f1_occupied_{part}"] = safe_ratio(2 * tp, 2 * tp + fp + fn)
    out["unseen_building_recall"] = safe_ratio(counts["n_found"], counts["n_unseen_buildings"])
    out["completion_recall"] = safe_ratio(counts["tp_partly_seen"], counts["n_partly_seen_unknown"])
    out["completion_ceiling"] = safe_ratio(counts["n_partly_seen_unknown"],
                                       counts["tp_unknown"] + counts["fn_unknown"])
    return out


def building_labels(truth_cells, labels: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """The buildings of a map as ``(label map, number of labels)``: 0 = no building, ``k > 0``
    the cells of building ``k``.

    ``labels`` (the map generator's building map) is checked and used when given; without it
    the buildings are the 8-connected components of the truth's occupied cells.  The one rule
    for every metric that counts buildings (:func:`prediction_metrics` and
    :mod:`genexplore.world.sample_metrics`).
    """
    truth = _cells("truth_cells", truth_cells)
    if labels is None:
        lab, n = ndimage.label(truth == OCCUPIED, ndimage.generate_binary_structure(2, 2))
        return lab, int(n)
    lab = np.asarray(labels)
    if lab.shape != truth.shape or not np.issubdtype(lab.dtype, np.integer) or (lab.size and lab.min() < 0):
        raise InputError(f"labels must be a non-negative integer [H, W] map of shape {truth.shape}")
    return lab, int(lab.max()) if lab.size else 0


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
    lab, n = building_labels(truth, labels)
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
