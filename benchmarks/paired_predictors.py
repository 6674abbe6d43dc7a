"""Two predictors on the same held-out snapshots: paired differences with intervals.

Used to accept a smaller (faster) network in place of a larger one: the candidate must stay
within the test set's noise of the reference on accuracy and IoU.  For every snapshot of the
test split at ``--levels`` (at most ``--max-per-level`` each, the same seeded subset as
``genexplore predictor evaluate``), both predictors predict on one torch thread and
:func:`genexplore.world.metrics.prediction_metrics` scores them.  Snapshots of one map are not
independent, so each metric is averaged per map first and the paired difference
(candidate - reference) is bootstrapped over maps (95 % percentile interval,
:func:`genexplore.experiment.uncertainty.bootstrap_interval`).  The same interval of the reference's own
per-map mean is printed beside it as the test set's noise.  Timing: median wall time of one
prediction of a 200 x 200 map, both models in the same loop (so the same machine load).

    OMP_NUM_THREADS=1 python benchmarks/paired_predictors.py --data test.zarr \\
        --reference lama --candidate runs/lama_small/final --max-per-level 100 --out paired.md
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

METRICS = ("accuracy_all", "accuracy_unknown", "iou_occupied_unknown", "f1_occupied_unknown")
LEVELS = (0.2, 0.35, 0.5, 0.65, 0.8)


def measure(data: str, reference: str, candidate: str, levels, max_per_level: int | None,
            seed: int) -> dict:
    import torch

    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors import load_predictor
    from genexplore.predictors.data import iter_rows
    from genexplore.predictors.evaluate import select_rows
    from genexplore.world.metrics import prediction_metrics

    torch.set_num_threads(1)
    store = SnapshotStore.open(data)
    models = {"reference": load_predictor(reference), "candidate": load_predictor(candidate)}
    per_map: dict[tuple[str, str, int], list[float]] = defaultdict(list)
    times: dict[str, list[float]] = defaultdict(list)
    n = 0
    for lv in levels:
        rows = select_rows(store, "test", lv, max_per_level, seed)
        for part, snaps, truths in iter_rows(store, "test", rows):
            for (m, _r, _l), snap, truth in zip(part, snaps, truths):
                labels = store.labels("test", int(m))
                n += 1
                for key, model in models.items():
                    t0 = time.perf_counter()
                    prob = model.predict(snap, n_samples=1, generator=0)
                    times[key].append(time.perf_counter() - t0)
                    scores = prediction_metrics(prob, snap, truth, labels)
                    for metric in METRICS:
                        per_map[(key, metric, int(m))].append(float(scores[metric]))
    return {"per_map": per_map, "times": times, "n_snapshots": n}


def table(result: dict, reference: str, candidate: str) -> str:
    from genexplore.experiment.uncertainty import bootstrap_interval

    per_map = result["per_map"]
    maps = sorted({m for (_k, _metric, m) in per_map})
    lines = [
        f"reference `{reference}`, candidate `{candidate}`: {result['n_snapshots']} held-out "
        f"snapshots of {len(maps)} maps; per-map means, 95 % bootstrap intervals over maps", "",
        "| metric | reference | candidate | candidate - reference | reference's own interval |",
        "| --- | --- | --- | --- | --- |",
    ]
    for metric in METRICS:
        ref = np.array([np.nanmean(per_map[("reference", metric, m)]) for m in maps])
        cand = np.array([np.nanmean(per_map[("candidate", metric, m)]) for m in maps])
        diff = cand - ref
        lo, hi = bootstrap_interval(diff)
        rlo, rhi = bootstrap_interval(ref)
        lines.append(f"| {metric} | {np.nanmean(ref):.4f} | {np.nanmean(cand):.4f} | "
                     f"{np.nanmean(diff):+.4f} [{lo:+.4f}, {hi:+.4f}] | "
                     f"[{rlo:.4f}, {rhi:.4f}] (half-width {(rhi - rlo) / 2:.4f}) |")
    t_ref = 1e3 * float(np.median(result["times"]["reference"]))
    t_cand = 1e3 * float(np.median(result["times"]["candidate"]))
    lines += ["", f"median ms per map, one thread: reference {t_ref:.1f}, candidate {t_cand:.1f} "
              f"({t_ref / t_cand:.2f}x)"]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="snapshot store with a test split")
    ap.add_argument("--reference", default="lama")
    ap.add_argument("--candidate", required=True)
    ap.add_argument("--levels", default=",".join(str(v) for v in LEVELS))
    ap.add_argument("--max-per-level", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()
    levels = [float(v) for v in args.levels.split(",")]
    result = measure(args.data, args.reference, args.candidate, levels, args.max_per_level,
                     args.seed)
    text = table(result, args.reference, args.candidate)
    print(text, end="")
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
