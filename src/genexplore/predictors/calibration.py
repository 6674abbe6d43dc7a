"""Temperature scaling of ``lama``: one scalar that makes its probabilities honest.

The uncertainty signals (:mod:`genexplore.uncertainty.signals`) read the predicted occupancy probability
``p``, so an over- or under-confident ``p`` misplaces them.  Temperature scaling (Guo et al.
2017, "On Calibration of Modern Neural Networks") divides the network's logits by one
scalar ``T`` fitted on held-out data: it changes no decision (``p > 0.5`` iff the logit is
> 0, whatever ``T``), only the confidence.

* :func:`snapshot_logits` runs the network (``T = 1``) on held-out snapshots and keeps, for
  the **unknown** pixels at model resolution (mask 1: the pixels the model inpaints), the logit
  and the target (the area-averaged true occupancy, :func:`genexplore.predictors.encoding.truth_to_image`,
  the same soft target the training loss uses).
* :func:`fit_temperature` minimises the mean binary cross-entropy (the NLL) of
  ``sigmoid(logit / T)`` over those pixels with :func:`scipy.optimize.minimize_scalar`
  (bounded, on ``log T``).
* :func:`unknown_cell_calibration` scores the result where it matters: the full
  ``predict`` pipeline (decoding back to the grid included) with ``LamaConfig.temperature``
  set, ECE on the unknown cells (:func:`genexplore.uncertainty.scores.calibration`), pooled.

The fit is done on model pixels because the temperature acts on logits there (decoding
interpolates probabilities, so it cannot be applied after), and judged on grid cells.

Command line (fit on half of the held-out maps, judge on the other half)::

    python -m genexplore.predictors.calibration --data heldout.zarr --split test
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from typing import Any, Sequence

import numpy as np

from genexplore.core.errors import InputError

#: The search interval of the temperature.
T_BOUNDS = (0.05, 20.0)


def snapshot_logits(predictor: Any, snaps: np.ndarray, truths: np.ndarray, *,
                    batch_size: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """``(logits, targets)`` float64 ``[N]``: the unknown pixels of every snapshot.

    ``predictor`` is a ``lama`` predictor (its ``forward_logits``; its own temperature is not
    applied); ``snaps``/``truths`` ``uint8 [B, H, W]`` as :meth:`SnapshotStore.read` returns them.
    """
    import torch

    from genexplore.predictors.encoding import encode, truth_to_image

    if not hasattr(predictor, "forward_logits"):
        raise InputError(f"temperature scaling needs a lama predictor, got {predictor.name!r}")
    s = predictor.resolution
    logits, targets = [], []
    for i in range(0, len(snaps), batch_size):
        enc = [encode(c, s) for c in snaps[i: i + batch_size]]
        image = predictor.to_tensor(np.stack([e.image for e in enc]))[:, None]
        mask = np.stack([e.mask for e in enc]).astype(bool)
        target = np.stack([truth_to_image(t, s) for t in truths[i: i + batch_size]])
        predictor.model.eval()
        with torch.inference_mode():
            out = predictor.forward_logits(image, predictor.to_tensor(mask.astype(np.float32))[:, None])
        out = out[:, 0].float().cpu().numpy()
        logits.append(out[mask].astype(np.float64))
        targets.append(target[mask].astype(np.float64))
    if not logits:
        raise InputError("temperature scaling needs at least one snapshot")
    return np.concatenate(logits), np.concatenate(targets)


def nll(logits: np.ndarray, targets: np.ndarray, temperature: float = 1.0) -> float:
    """Mean binary cross-entropy (nats) of ``sigmoid(logits / temperature)`` against ``targets``."""
    z = np.asarray(logits, np.float64) / float(temperature)
    t = np.asarray(targets, np.float64)
    # BCE with logits, stable: max(z, 0) - z t + log(1 + exp(-|z|))
    return float(np.mean(np.maximum(z, 0.0) - z * t + np.log1p(np.exp(-np.abs(z)))))


def fit_temperature(logits: np.ndarray, targets: np.ndarray,
                    bounds: tuple[float, float] = T_BOUNDS) -> float:
    """The temperature minimising :func:`nll` (bounded scalar search on ``log T``)."""
    from scipy.optimize import minimize_scalar

    logits = np.asarray(logits, np.float64)
    targets = np.asarray(targets, np.float64)
    if logits.shape != targets.shape or logits.ndim != 1 or logits.size == 0:
        raise InputError(f"logits and targets must be equal non-empty 1-d arrays, got "
                         f"{logits.shape} and {targets.shape}")
    if not (np.all((targets >= 0) & (targets <= 1)) and np.isfinite(logits).all()):
        raise InputError("targets must lie in [0, 1] and logits must be finite")
    res = minimize_scalar(lambda u: nll(logits, targets, math.exp(u)),
                          bounds=(math.log(bounds[0]), math.log(bounds[1])), method="bounded",
                          options={"xatol": 1e-4})
    return float(math.exp(res.x))


def with_temperature(predictor: Any, temperature: float) -> Any:
    """A ``lama`` predictor sharing ``predictor``'s network, with another temperature."""
    from copy import copy

    other = copy(predictor)  # shares the torch module: no second copy of the weights
    other.config = dataclasses.replace(predictor.config, temperature=float(temperature))
    return other


def snapshot_calibrations(predictor: Any, snaps: np.ndarray, truths: np.ndarray, *,
                          observable_only: bool = False, n_bins: int = 10) -> list[dict[str, Any]]:
    """:func:`genexplore.uncertainty.scores.calibration` of ``predictor.predict`` per snapshot, on its
    unknown cells (with ``observable_only``: its unknown cells a lidar can ever see,
    :func:`genexplore.world.grid.observable_mask`, the cells the mission's accuracy counts)."""
    from genexplore.uncertainty.scores import calibration
    from genexplore.world.grid import OCCUPIED, UNKNOWN, observable_mask

    results = []
    for i in range(0, len(snaps), 16):
        probs = predictor.predict_many(list(snaps[i: i + 16]))[:, 0]
        for p, c, t in zip(probs, snaps[i: i + 16], truths[i: i + 16]):
            mask = c == UNKNOWN
            if observable_only:
                mask &= observable_mask(t)
            results.append(calibration(p, t == OCCUPIED, mask, n_bins=n_bins))
    return results


def unknown_cell_calibration(predictor: Any, snaps: np.ndarray, truths: np.ndarray,
                             n_bins: int = 10, *, observable_only: bool = False) -> dict[str, Any]:
    """Pooled :func:`snapshot_calibrations`: the ECE and reliability bins over all snapshots."""
    from genexplore.uncertainty.scores import pool_calibration

    return pool_calibration(snapshot_calibrations(predictor, snaps, truths, n_bins=n_bins,
                                                  observable_only=observable_only))


def bootstrap_ece_difference(before: list[dict[str, Any]], after: list[dict[str, Any]],
                             groups: np.ndarray, *, n_boot: int = 1000,
                             seed: int = 0) -> tuple[float, float]:
    """95 % interval of pooled ECE(after) - ECE(before), resampling ``groups`` (the maps:
    snapshots of one map are not independent) with replacement, paired."""
    from genexplore.uncertainty.scores import pool_calibration

    groups = np.asarray(groups)
    ids = np.unique(groups)
    members = [np.flatnonzero(groups == g) for g in ids]
    rng = np.random.default_rng(seed)
    diffs = []
    for _ in range(n_boot):
        pick = np.concatenate([members[j] for j in rng.integers(0, len(ids), len(ids))])
        diffs.append(pool_calibration([after[k] for k in pick])["ece"]
                     - pool_calibration([before[k] for k in pick])["ece"])
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return float(lo), float(hi)


def split_rows(store: Any, split: str, levels: Sequence[float] | None = None):
    """``(fit_rows, eval_rows)``: the split's snapshots of the first and the second half of its maps."""
    rows = store.index(split, levels=levels)
    maps = np.unique(rows[:, 0])
    if len(maps) < 2:
        raise InputError(f"split {split!r} of {store.path} needs at least 2 maps to fit and judge")
    cut = maps[len(maps) // 2]
    return rows[rows[:, 0] < cut], rows[rows[:, 0] >= cut]


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Fit the temperature of a lama checkpoint on half of a held-out split, judge on the rest."""
    ap = argparse.ArgumentParser(prog="python -m genexplore.predictors.calibration",
                                 description=main.__doc__)
    ap.add_argument("--data", required=True, help="held-out snapshot store (zarr)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--model", default="lama", help="lama name or checkpoint folder")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)

    import torch

    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors import load_predictor

    torch.set_num_threads(args.threads)
    store = SnapshotStore.open(args.data)
    predictor = with_temperature(load_predictor(args.model), 1.0)
    fit_rows, eval_rows = split_rows(store, args.split)
    snaps, truths = store.read(args.split, fit_rows)
    logits, targets = snapshot_logits(predictor, snaps, truths)
    t = fit_temperature(logits, targets)
    esnaps, etruths = store.read(args.split, eval_rows)
    elog, etgt = snapshot_logits(predictor, esnaps, etruths)
    from genexplore.uncertainty.scores import pool_calibration

    ece = {}
    for cells, observable_only in (("unknown", False), ("unknown_observable", True)):
        before = snapshot_calibrations(predictor, esnaps, etruths, observable_only=observable_only)
        after = snapshot_calibrations(with_temperature(predictor, t), esnaps, etruths,
                                      observable_only=observable_only)
        ece[cells] = {
            "before": pool_calibration(before)["ece"], "after": pool_calibration(after)["ece"],
            "n_cells": pool_calibration(before)["n"],
            "after_minus_before_95ci": bootstrap_ece_difference(before, after, eval_rows[:, 0]),
            "per_level": {
                f"{store.levels(args.split)[li]:.2f}": [
                    pool_calibration([b for b, r in zip(before, eval_rows) if r[2] == li])["ece"],
                    pool_calibration([a for a, r in zip(after, eval_rows) if r[2] == li])["ece"]]
                for li in np.unique(eval_rows[:, 2])},
        }
    report = {
        "data": str(store.path), "split": args.split, "model": args.model,
        "fit_maps": int(len(np.unique(fit_rows[:, 0]))), "fit_snapshots": int(len(fit_rows)),
        "eval_maps": int(len(np.unique(eval_rows[:, 0]))), "eval_snapshots": int(len(eval_rows)),
        "temperature": t,
        "nll_fit_before": nll(logits, targets), "nll_fit_after": nll(logits, targets, t),
        "nll_eval_before": nll(elog, etgt), "nll_eval_after": nll(elog, etgt, t),
        "ece_eval": ece,
    }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
