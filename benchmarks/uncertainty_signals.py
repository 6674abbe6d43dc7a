"""Offline check of the uncertainty signals: which one points at the prediction's errors?

For each town ``(0, i)`` (:func:`genexplore.world.town.town_from_seed`, the experiment's towns and
trial generators ``default_rng(SeedSequence([0, i]))``), one real mission trial runs with
the ``visible`` reward and the shipped ``lama``, recording the team map at every prediction
step (``MissionConfig(frame_period_s=2.5)``: the frame is taken right after the mission's
own prediction, so it is the map the predictor saw).  The trial stops just after the last
scored level (what happens before that does not depend on when it stops).  The recorded
stream of maps is then replayed offline: at every step the shipped ``lama`` predicts the map
under the 8 dihedral symmetries in one batch (:mod:`genexplore.predictors.augment`); the
identity view is "the latest prediction", and every signal is fed the same predictions:

* ``paper``: the paper's saturating belief (K = 1, the identity view), as in ``main``;
* ``predictive``: H(p) of the latest prediction;
* ``stream tau=N``: the binary entropy of the decaying mean of the stream, time constant N
  prediction steps (2.5 s each);
* ``tta total`` / ``tta epistemic`` / ``tta aleatoric``: the ``samples`` signal on the 8
  augmented views (entropy of their mean, its mutual-information part, the expected entropy);
* ``tta stream tau=4``: the ``stream`` signal fed the 8-view mean;
* ``distance``: the distance (cells) to the nearest known cell, a baseline with no model,
  and ``proximity``, its negative (the two orientations: AUROC(proximity) = 1 - AUROC(distance));
* ``oracle``: the error itself (ground truth; AUROC 1 by construction, a sanity check).

At the first step with 20 / 35 / 50 % of the observable cells explored, each signal is scored
as a detector of "this unknown observable cell is wrong in the latest prediction" (wrong =
``(p >= 0.5) != truth occupied``): AUROC and average precision
(:func:`genexplore.uncertainty.scores.uncertainty_scores`), and the calibration error of ``p`` on those
cells.  Writes ``uncertainty_signals.csv`` (per town, signal, level) and
``uncertainty_signals.md`` (mean over towns, and min-max).  Run (about 10 CPU minutes)::

    PYTHONPATH=src OMP_NUM_THREADS=1 nice -n 10 python benchmarks/uncertainty_signals.py \\
        --towns 5 --out out/uncertainty_signals

Measured (session 5, towns (0, 0)-(0, 4), shipped lama with temperature 0.918; mean AUROC
over towns at 20 / 35 / 50 % explored): paper .54/.64/.66, predictive .76/.86/.93, stream
tau=2/4/8 .76/.86/.93, .76/.86/.93, .76/.85/.93, tta total .76/.87/.93, tta epistemic
.66/.82/.88, proximity .57/.64/.64.  The belief of the paper is the outlier; the predictor's
own entropy, its decaying mean and the 8-view total rank the errors almost identically
(test-time augmentation adds no information worth its 8x inference cost here), and the
views' disagreement alone is worse than the entropy of their mean.  Temperature scaling
changes no ``predictive`` AUROC (H(sigmoid(z / T)) ranks cells by |z| for any T).
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

LEVELS = (0.2, 0.35, 0.5)
STREAM_TAUS = (2.0, 4.0, 8.0)


def record_trial(i: int, predictor, levels=LEVELS):
    """One visible-reward trial on town (0, i), frames at every prediction step."""
    from genexplore.mission import MissionConfig, run_trial
    from genexplore.world.town import town_from_seed

    town = town_from_seed((0, i))
    cfg = MissionConfig(predictor="lama", reward="visible", frame_period_s=2.5,
                        stop_coverage=min(1.0, max(levels) + 0.02),
                        snapshot_coverages=tuple(levels))
    rng = np.random.default_rng(np.random.SeedSequence([0, i]))
    return town, run_trial(town, cfg, rng, predictor=predictor)


def make_signals(shape):
    from genexplore.uncertainty.signals import SignalConfig, make_signal

    signals = {"paper": ("id", make_signal("paper", shape)),
               "predictive": ("id", make_signal("predictive", shape))}
    for tau in STREAM_TAUS:
        signals[f"stream tau={tau:g}"] = (
            "id", make_signal("stream", shape, SignalConfig(stream_tau_steps=tau)))
    for part in ("total", "epistemic", "aleatoric"):
        signals[f"tta {part}"] = ("tta", make_signal("samples", shape,
                                                     SignalConfig(samples_part=part)))
    signals["tta stream tau=4"] = ("tta", make_signal("stream", shape,
                                                      SignalConfig(stream_tau_steps=4.0)))
    signals["oracle"] = ("id", make_signal("oracle", shape))
    return signals


def replay(truth: np.ndarray, frames: np.ndarray, predictor, levels=LEVELS):
    """Feed every signal the stream; score them at each level. Rows of dicts, and timings."""
    from scipy.ndimage import distance_transform_edt

    from genexplore.predictors.augment import predict_augmented
    from genexplore.uncertainty.scores import calibration, uncertainty_scores
    from genexplore.world.grid import OCCUPIED, UNKNOWN, coverage, observable_mask

    observable = observable_mask(truth)
    truth_occ = truth == OCCUPIED
    signals = make_signals(truth.shape)
    pending = list(levels)
    rows, tta_s = [], []
    for step, cells in enumerate(frames):
        t0 = time.perf_counter()
        views = predict_augmented(predictor, cells)  # [8, H, W], one batch
        tta_s.append(time.perf_counter() - t0)
        latest = views[:1]
        for _, (src, sig) in signals.items():
            sig.update(views if src == "tta" else latest, cells, truth_cells=truth)
        explored = coverage(cells, observable)
        while pending and explored >= pending[0] - 1e-12:
            level = pending.pop(0)
            p = latest[0]
            unknown = cells == UNKNOWN
            mask = unknown & observable
            wrong = (p >= 0.5) != truth_occ
            values = {name: sig.entropy for name, (_, sig) in signals.items()}
            values["distance"] = distance_transform_edt(unknown)
            values["proximity"] = -values["distance"]
            ece = calibration(p, truth_occ, mask)["ece"]
            for name, v in values.items():
                r = uncertainty_scores(v, wrong, mask)
                rows.append({"level": level, "step": step, "explored": explored, "signal": name,
                             "auroc": r["auroc"], "average_precision": r["average_precision"],
                             "n_cells": r["n"], "n_wrong": r["n_wrong"],
                             "prevalence": r["prevalence"], "ece_p": ece})
        if not pending:
            break
    return rows, tta_s


def markdown(rows, n_towns: int, levels=LEVELS) -> str:
    signals = list(dict.fromkeys(r["signal"] for r in rows))
    out = [f"Mean over {n_towns} towns (min-max in brackets); cells: unknown observable cells "
           "of the latest frame at each level; wrong = (p >= 0.5) != truth occupied.", ""]
    for key, title in (("auroc", "AUROC"), ("average_precision", "Average precision")):
        out += [f"### {title}", "",
                "| signal | " + " | ".join(f"{int(round(lv * 100))} % explored" for lv in levels)
                + " |", "| --- |" + " --- |" * len(levels)]
        for s in signals:
            cells = []
            for lv in levels:
                v = np.array([r[key] for r in rows if r["signal"] == s and r["level"] == lv])
                v = v[np.isfinite(v)]
                cells.append(f"{v.mean():.3f} [{v.min():.2f}-{v.max():.2f}]" if v.size else "n/a")
            out.append(f"| {s} | " + " | ".join(cells) + " |")
        out.append("")
    out += ["### The cells scored", "", "| level | wrong share (AP of a random signal) | "
            "lama ECE on them |", "| --- | --- | --- |"]
    for lv in levels:
        sel = [r for r in rows if r["signal"] == "paper" and r["level"] == lv]
        out.append(f"| {int(round(lv * 100))} % | {np.mean([r['prevalence'] for r in sel]):.3f} | "
                   f"{np.mean([r['ece_p'] for r in sel]):.3f} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--towns", type=int, default=5, help="towns (0, 0)..(0, N-1)")
    ap.add_argument("--out", type=Path, default=Path("out/uncertainty_signals"))
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)

    import torch

    from genexplore.core.fileio import atomic_path, atomic_write_text
    from genexplore.predictors import load_predictor

    torch.set_num_threads(args.threads)
    predictor = load_predictor("lama")
    all_rows, tta = [], []
    for i in range(args.towns):
        t0 = time.perf_counter()
        town, log = record_trial(i, predictor)
        t1 = time.perf_counter()
        rows, tta_s = replay(log.truth, log.frames["cells"], predictor)
        for r in rows:
            r["town"] = f"(0, {i})"
        all_rows += rows
        tta += tta_s
        print(f"town (0, {i}): trial {t1 - t0:.0f} s, {len(log.frames['cells'])} frames, "
              f"replay {time.perf_counter() - t1:.0f} s", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    fields = ["town", "level", "step", "explored", "signal", "auroc", "average_precision",
              "n_cells", "n_wrong", "prevalence", "ece_p"]
    with atomic_path(args.out / "uncertainty_signals.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(all_rows)
    md = markdown(all_rows, args.towns)
    md += (f"\nTest-time augmentation (8 views, one batch of lama on {args.threads} thread(s)): "
           f"median {1000 * np.median(tta):.0f} ms per prediction step (wall).\n")
    atomic_write_text(args.out / "uncertainty_signals.md", md)
    print(md)


if __name__ == "__main__":
    main()
