"""Does ``ldm`` with fewer DPM-Solver++ steps predict as well?  Paired, on held-out snapshots.

For every selected test snapshot each step count samples K maps from the **same** initial
noise (the same generator seed; DPM-Solver++ 2M is deterministic given it), so the
differences are paired.  Per step count: pooled unknown-cell accuracy and occupied IoU among
the unknown cells (the K samples averaged, thresholded at 0.5, as ``predictor evaluate``
does), and the difference from the reference step count with a 95 % map-bootstrap interval
(maps resampled with replacement, each with all its snapshots, ``--boot`` times).
Also: CPU seconds per map (1 torch thread, or ``--threads``).

    genexplore dataset generate --train-maps 1 --train-rollouts 1 --test-maps 40 \\
        --test-rollouts 2 --seed 21 --workers 1 --out /tmp/infer_test.zarr
    OMP_NUM_THREADS=1 python benchmarks/ldm_steps.py --data /tmp/infer_test.zarr \\
        --steps 20,12,10 --per-level 16 --out ldm_steps.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np


def _pooled(rows: list[dict[str, float]]) -> tuple[float, float]:
    tp, fp, fn, tn = (sum(r[k] for r in rows) for k in ("tp", "fp", "fn", "tn"))
    return (tp + tn) / max(tp + fp + fn + tn, 1), tp / max(tp + fp + fn, 1)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--steps", default="20,12,10", help="step counts; the first is the reference")
    ap.add_argument("--levels", default="0.2,0.35,0.5,0.65,0.8")
    ap.add_argument("--per-level", type=int, default=16)
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--boot", type=int, default=2000)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    import torch

    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors import load_predictor
    from genexplore.predictors.data import iter_rows
    from genexplore.predictors.evaluate import select_rows
    from genexplore.world.metrics import prediction_metrics

    torch.set_num_threads(args.threads)
    steps = [int(s) for s in args.steps.split(",")]
    base = load_predictor("ldm")
    predictors = {}
    for n in steps:
        p = load_predictor("ldm")
        p.config = dataclasses.replace(base.config, num_inference_steps=n)
        predictors[n] = p
    store = SnapshotStore.open(args.data)
    per = {n: [] for n in steps}
    maps, cpu = [], {n: [] for n in steps}
    for lv in (float(x) for x in args.levels.split(",")):
        rows = select_rows(store, "test", lv, args.per_level, args.seed)
        for part, snaps, truths in iter_rows(store, "test", rows):
            for (m, ro, li), snap, truth in zip(part, snaps, truths):
                labels = store.labels("test", int(m))
                maps.append(int(m))
                for n, p in predictors.items():
                    gen = np.random.default_rng(np.random.SeedSequence([args.seed, int(m), int(ro), int(li)]))
                    c0 = time.thread_time()
                    prob = p.predict(snap, n_samples=args.samples, generator=gen)
                    cpu[n].append(time.thread_time() - c0)
                    r = prediction_metrics(prob, snap, truth, labels)
                    per[n].append({k: r[f"{k}_unknown"] for k in ("tp", "fp", "fn", "tn")})
    maps = np.asarray(maps)
    unique = np.unique(maps)
    rng = np.random.default_rng(args.seed)
    index = {m: np.flatnonzero(maps == m) for m in unique}
    ref = steps[0]
    out = {"data": args.data, "snapshots": len(maps), "maps": len(unique),
           "samples": args.samples, "threads": args.threads, "steps": {}}
    boots = [np.concatenate([index[m] for m in rng.choice(unique, len(unique))])
             for _ in range(args.boot)]
    for n in steps:
        acc, iou = _pooled(per[n])
        entry = {"accuracy_unknown": acc, "iou_unknown": iou,
                 "cpu_s_per_map_median": float(np.median(cpu[n]))}
        if n != ref:
            d_acc, d_iou = [], []
            for b in boots:
                a1, i1 = _pooled([per[n][i] for i in b])
                a0, i0 = _pooled([per[ref][i] for i in b])
                d_acc.append(a1 - a0)
                d_iou.append(i1 - i0)
            entry["accuracy_diff"] = acc - _pooled(per[ref])[0]
            entry["accuracy_diff_95"] = [float(np.percentile(d_acc, 2.5)),
                                         float(np.percentile(d_acc, 97.5))]
            entry["iou_diff"] = iou - _pooled(per[ref])[1]
            entry["iou_diff_95"] = [float(np.percentile(d_iou, 2.5)),
                                    float(np.percentile(d_iou, 97.5))]
        out["steps"][n] = entry
    text = json.dumps(out, indent=2)
    print(text)
    if args.out:
        from pathlib import Path

        from genexplore.core.fileio import atomic_write_text

        atomic_write_text(Path(args.out), text + "\n")
    return out


if __name__ == "__main__":  # pragma: no cover
    main()
