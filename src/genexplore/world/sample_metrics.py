"""Quality of each sample of a generative predictor, beside the metrics of their mean.

:func:`genexplore.world.metrics.prediction_metrics` scores the *mean* of K samples
thresholded at 0.5, which hides what a sampler does: K samples that each draw a building in a
different place average to nothing, and speckle averages away.  :func:`sample_metrics` scores
the samples one by one.  Definitions, for one snapshot (observed map, truth, K samples of
occupancy probability ``[K, H, W]``):

* A sample's **occupied cells** are the unknown cells of the observation where its
  probability is > 0.5 (thresholded on its own; known cells are never scored, as in the
  mean's metrics).
* **Per-sample IoU** (``iou_sample``): the IoU of the occupied class among the unknown cells,
  from confusion counts summed over the K samples (and, pooled, over snapshots):
  ``sum tp / (sum tp + sum fp + sum fn)``.
* **Buildings** are those of :func:`genexplore.world.metrics.building_labels` (the map
  generator's building labels when given, else the 8-connected components of the truth's
  occupied cells), the same buildings the mean's ``unseen_building_recall`` counts.  A
  building is **wholly unseen** when none of its cells is observed.  A sample **places** a
  wholly unseen building when at least half of the building's cells are occupied in that
  sample (``hits >= 0.5 * size``; the mean's column asks for more than half).
* ``unseen_recall_any``: wholly unseen buildings placed by at least one of the K samples /
  wholly unseen buildings.
* ``unseen_recall_sample``: the mean over the K samples of the share of wholly unseen
  buildings placed; pooled as placements summed over samples and snapshots /
  (K x wholly unseen buildings summed over snapshots), which is that mean when every
  snapshot has the same K.
* ``unseen_precision_sample``: a sample **draws in wholly unknown space** each 8-connected
  component of its occupied cells none of whose cells is observed or 8-adjacent to an
  observed cell (a component that touches an observed cell extends something seen, and is
  scored by the completion measures instead).  Such a component is **right** when at least
  half of its own cells are cells of a truth building (of any building: a component may
  span two).  The column is right components / drawn components, both summed over samples
  (and snapshots); NaN when no sample draws any.  ``n_drawn_unseen`` is that denominator.
* ``diversity``: the mean over the K (K - 1) / 2 pairs of samples of the share of unknown
  cells on which the two differ; computed per cell as ``c (K - c)`` differing pairs for ``c``
  samples occupied there, and pooled as differing (pair, cell)s / (pairs x unknown cells)
  summed over snapshots.  NaN for K = 1; the evaluation also reports NaN for a
  deterministic family (its K samples are equal by contract, so 0 would say nothing).
* ``occupied_share_sample``: occupied cells summed over samples / (K x unknown cells);
  ``occupied_share_truth``: occupied truth cells among the unknown cells / unknown cells.  A
  sampler that speckles shows an excess of the first over the second.

Every ratio is returned with its counts so snapshots can be pooled
(:func:`pool_sample_metrics` sums the counts and recomputes the ratios); a ratio whose
denominator is 0 is NaN.  The counts need the samples themselves, which ``predict`` returns
(``[K, H, W]``), so no extra prediction is made for them.

scipy and :mod:`genexplore.world.metrics` (numba) are imported inside the functions, so the
evaluation can read :data:`SAMPLE_COLUMNS` without loading them (``genexplore --help`` must
not).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from genexplore.core.errors import InputError
from genexplore.world.grid import OCCUPIED, UNKNOWN, _check_cells

#: The ratios :func:`sample_metrics` returns, in the order of the evaluation's columns.
SAMPLE_COLUMNS = (
    "iou_sample", "unseen_recall_any", "unseen_recall_sample", "unseen_precision_sample",
    "diversity", "occupied_share_sample", "occupied_share_truth", "n_drawn_unseen",
)
#: The counts behind them (summed when pooling).
SAMPLE_COUNTS = (
    "tp_sample", "fp_sample", "fn_sample", "n_unseen", "n_unseen_samples", "n_placed_any",
    "n_placed", "n_drawn_unseen", "n_drawn_right", "n_differ", "n_pair_cells",
    "n_occupied_sample", "n_sample_cells", "n_occupied_truth", "n_unknown",
)
#: 8-connectivity (the 3 x 3 block).
_EIGHT = np.ones((3, 3), bool)


def _ratios(c: dict[str, int]) -> dict[str, float]:
    from genexplore.world.metrics import safe_ratio

    return {
        "iou_sample": safe_ratio(c["tp_sample"], c["tp_sample"] + c["fp_sample"] + c["fn_sample"]),
        "unseen_recall_any": safe_ratio(c["n_placed_any"], c["n_unseen"]),
        "unseen_recall_sample": safe_ratio(c["n_placed"], c["n_unseen_samples"]),
        "unseen_precision_sample": safe_ratio(c["n_drawn_right"], c["n_drawn_unseen"]),
        "diversity": safe_ratio(c["n_differ"], c["n_pair_cells"]),
        "occupied_share_sample": safe_ratio(c["n_occupied_sample"], c["n_sample_cells"]),
        "occupied_share_truth": safe_ratio(c["n_occupied_truth"], c["n_unknown"]),
    }


def sample_metrics(samples, observed_cells, truth_cells,
                   labels: np.ndarray | None = None) -> dict[str, float]:
    """The per-sample measures of one snapshot (module docstring), ratios and counts.

    ``samples``: occupancy probabilities ``[K, H, W]`` (or one ``[H, W]`` map, K = 1) in
    [0, 1]; ``labels``: the building map, as for :func:`~genexplore.world.metrics.prediction_metrics`.
    """
    from scipy import ndimage

    from genexplore.world.metrics import building_labels

    obs = _check_cells(observed_cells, "observed_cells")
    truth = _check_cells(truth_cells, "truth_cells")
    if obs.shape != truth.shape:
        raise InputError(f"observed_cells shape {obs.shape} differs from truth_cells shape {truth.shape}")
    p = np.asarray(samples)
    if p.ndim == 2:
        p = p[None]
    if p.ndim != 3 or p.shape[1:] != obs.shape or p.shape[0] < 1:
        raise InputError(f"samples must be [K, H, W] or [H, W] with (H, W) = {obs.shape}, "
                         f"got {np.shape(samples)}")
    if not np.all((p >= 0) & (p <= 1)):
        raise InputError("samples must hold occupancy probabilities in [0, 1]")
    k = int(p.shape[0])
    unknown = obs == UNKNOWN
    known = ~unknown
    true_occ = truth == OCCUPIED
    occ = (p > 0.5) & unknown  # [K, H, W]: each sample's occupied unknown cells
    n_unknown = int(unknown.sum())
    t_unk = true_occ & unknown
    tp = int((occ & t_unk).sum())
    n_occ = int(occ.sum())
    n_true = int(t_unk.sum())
    counts = {"tp_sample": tp, "fp_sample": n_occ - tp, "fn_sample": k * n_true - tp,
              "n_occupied_sample": n_occ, "n_sample_cells": k * n_unknown,
              "n_occupied_truth": n_true, "n_unknown": n_unknown}
    # wholly unseen buildings and the samples that place them
    lab, n = building_labels(truth, labels)
    flat = lab.ravel()
    size = np.bincount(flat, minlength=n + 1)
    seen = np.bincount(flat, weights=known.ravel(), minlength=n + 1)
    unseen = (size > 0) & (seen == 0)
    unseen[0] = False
    placed = np.stack([
        unseen & (np.bincount(flat, weights=o.ravel(), minlength=n + 1) >= 0.5 * size)
        for o in occ])  # [K, n + 1]
    counts["n_unseen"] = int(unseen.sum())
    counts["n_unseen_samples"] = k * counts["n_unseen"]
    counts["n_placed_any"] = int(placed.any(axis=0).sum())
    counts["n_placed"] = int(placed.sum())
    # components drawn in wholly unknown space: 8-connected within each sample, none of whose
    # cells is observed or 8-adjacent to an observed cell
    near_known = ndimage.binary_dilation(known, structure=_EIGHT)
    in_building = lab > 0
    drawn = right = 0
    for o in occ:
        comp, m = ndimage.label(o, _EIGHT)
        if m == 0:
            continue
        cflat = comp.ravel()
        csize = np.bincount(cflat, minlength=m + 1)
        touches = np.bincount(cflat, weights=near_known.ravel(), minlength=m + 1) > 0
        on_building = np.bincount(cflat, weights=in_building.ravel(), minlength=m + 1)
        free_standing = ~touches
        free_standing[0] = False
        drawn += int(free_standing.sum())
        right += int((free_standing & (on_building >= 0.5 * csize)).sum())
    counts["n_drawn_unseen"] = drawn
    counts["n_drawn_right"] = right
    # diversity: c samples occupied on a cell -> c (K - c) differing pairs there
    c = occ.sum(axis=0, dtype=np.int64)[unknown]
    counts["n_differ"] = int((c * (k - c)).sum())
    counts["n_pair_cells"] = k * (k - 1) // 2 * n_unknown
    return {**_ratios(counts), **counts}


def pool_sample_metrics(rows: Iterable[dict[str, float]]) -> dict[str, float]:
    """Pool :func:`sample_metrics` results: sum the counts, recompute the ratios from them."""
    total = {key: 0 for key in SAMPLE_COUNTS}
    for row in rows:
        for key in SAMPLE_COUNTS:
            total[key] += int(row[key])
    return {**_ratios(total), **total}
