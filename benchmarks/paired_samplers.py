"""Two samplers on the same held-out snapshots and noise: per-level paired differences.

Used to decide whether a retrained sampler (e.g. ``ldm`` continued with v-prediction) replaces
the shipped one.  It predicts exactly what ``genexplore predictor evaluate --samples K
--max-per-level N`` predicts for model 0 of a run: the same seeded snapshot subset per level
(:func:`genexplore.predictors.evaluate.select_rows`) and the same generator per snapshot
(``SeedSequence([seed, 0, map, rollout, level index])``), so both models see the same noise
and the differences are paired.  ``--every E`` keeps every E-th of those snapshots (a subset
of the evaluation's, to fit the CPU time; the evaluation itself pools all of them).

Measures are pooled as the evaluation pools them: confusion and building counts summed over
the snapshots of a level, ratios taken of the sums (accuracy and occupied IoU of the mean of
the K samples on the unknown cells, per-sample IoU, unseen buildings placed by >= 1 of K,
precision of what samples draw in wholly unknown space, diversity).  Snapshots of one map
are not independent, so the interval of a difference (candidate - reference) is a cluster
bootstrap over maps: maps drawn with replacement, each with all its snapshots of the level,
``--boot`` times, 95 % percentile interval; the reference's own interval is printed beside it
as the test set's noise.  CPU time: process time of one ``predict`` call (K samples, one torch
thread), both models in the same loop, so under the same machine load.  FID is not here:
its interval would need the Inception features of every bootstrap resample.

    OMP_NUM_THREADS=1 python benchmarks/paired_samplers.py --data test500.zarr \\
        --reference ldm --candidate runs/ldm_v/final --samples 4 --max-per-level 500 \\
        --every 5 --out paired.md
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

LEVELS = (0.2, 0.35, 0.5, 0.65, 0.8)
#: name -> (numerator counts, denominator counts) of a pooled ratio
RATIOS = {
    "accuracy_unknown": (("tp_unknown", "tn_unknown"),
                         ("tp_unknown", "fp_unknown", "fn_unknown", "tn_unknown")),
    "iou_occupied_unknown": (("tp_unknown",), ("tp_unknown", "fp_unknown", "fn_unknown")),
    "iou_sample": (("tp_sample",), ("tp_sample", "fp_sample", "fn_sample")),
    "unseen_recall_any": (("n_placed_any",), ("n_unseen",)),
    "unseen_precision_sample": (("n_drawn_right",), ("n_drawn_unseen",)),
    "diversity": (("n_differ",), ("n_pair_cells",)),
}
COUNTS = sorted({k for num, den in RATIOS.values() for k in (*num, *den)})


def measure(data: str, reference: str, candidate: str, levels, n_samples: int,
            max_per_level: int | None, every: int, seed: int) -> dict:
    import torch

    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors import load_predictor
    from genexplore.predictors.data import iter_rows
    from genexplore.predictors.evaluate import select_rows
    from genexplore.world.metrics import prediction_metrics
    from genexplore.world.sample_metrics import sample_metrics

    torch.set_num_threads(1)
    store = SnapshotStore.open(data)
    models = {"reference": load_predictor(reference), "candidate": load_predictor(candidate)}
    # per (model, level): one row of counts per snapshot, and the snapshot's map
    counts: dict[tuple[str, float], list[list[int]]] = defaultdict(list)
    maps: dict[float, list[int]] = defaultdict(list)
    cpu: dict[str, list[float]] = defaultdict(list)
    for lv in levels:
        rows = select_rows(store, "test", lv, max_per_level, seed)[::every]
        for part, snaps, truths in iter_rows(store, "test", rows):
            for (m, ro, li), snap, truth in zip(part, snaps, truths):
                labels = store.labels("test", int(m))
                maps[lv].append(int(m))
                for key, model in models.items():
                    gen = np.random.default_rng(np.random.SeedSequence(
                        [seed, 0, int(m), int(ro), int(li)]))
                    c0 = time.process_time()
                    prob = model.predict(snap, n_samples=n_samples, generator=gen)
                    cpu[key].append(time.process_time() - c0)
                    scores = {**prediction_metrics(prob, snap, truth, labels),
                              **sample_metrics(prob, snap, truth, labels)}
                    counts[(key, lv)].append([int(scores[c]) for c in COUNTS])
    return {"counts": counts, "maps": maps, "cpu": cpu}


def _ratio(total: np.ndarray, name: str) -> np.ndarray:
    num, den = RATIOS[name]
    n = sum(total[..., COUNTS.index(k)] for k in num)
    d = sum(total[..., COUNTS.index(k)] for k in den)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(d > 0, n / np.maximum(d, 1), np.nan)


def table(result: dict, reference: str, candidate: str, levels, n_boot: int, seed: int) -> str:
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    groups = [*[(f"{round(lv * 100)} %", [lv]) for lv in levels], ("all", list(levels))]
    lines = [f"reference `{reference}`, candidate `{candidate}`; pooled as `predictor evaluate` "
             f"pools; 95 % cluster-bootstrap intervals over maps ({n_boot} resamples)", ""]
    for name in RATIOS:
        lines += [f"**{name}**", "",
                  "| level | snapshots (maps) | reference [own interval] | candidate | "
                  "candidate - reference [95 %] |", "| --- | --- | --- | --- | --- |"]
        for title, lvs in groups:
            per_map = {}
            for key in ("reference", "candidate"):
                rows = np.concatenate([np.asarray(result["counts"][(key, lv)], float)
                                       for lv in lvs])
                ms = np.concatenate([np.asarray(result["maps"][lv]) for lv in lvs])
                uniq, inv = np.unique(ms, return_inverse=True)
                sums = np.zeros((len(uniq), len(COUNTS)))
                np.add.at(sums, inv, rows)
                per_map[key] = sums
            n_maps = len(per_map["reference"])
            w = rng.multinomial(n_maps, np.full(n_maps, 1.0 / n_maps), size=n_boot).astype(float)
            ref, cand = (_ratio(per_map[k].sum(0), name) for k in ("reference", "candidate"))
            ref_b = _ratio(w @ per_map["reference"], name)
            diff_b = _ratio(w @ per_map["candidate"], name) - ref_b
            rlo, rhi = np.nanpercentile(ref_b, [2.5, 97.5])
            lo, hi = np.nanpercentile(diff_b, [2.5, 97.5])
            n_snap = int(sum(len(result["maps"][lv]) for lv in lvs))
            lines.append(f"| {title} | {n_snap} ({n_maps}) | {ref:.4f} [{rlo:.4f}, {rhi:.4f}] | "
                         f"{cand:.4f} | {cand - ref:+.4f} [{lo:+.4f}, {hi:+.4f}] |")
        lines.append("")
    c_ref = 1e3 * float(np.median(result["cpu"]["reference"]))
    c_cand = 1e3 * float(np.median(result["cpu"]["candidate"]))
    lines.append(f"median CPU ms per prediction (K samples, one torch thread, same loop): "
                 f"reference {c_ref:.0f}, candidate {c_cand:.0f}")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="snapshot store with a test split")
    ap.add_argument("--reference", default="ldm")
    ap.add_argument("--candidate", required=True)
    ap.add_argument("--levels", default=",".join(str(v) for v in LEVELS))
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--max-per-level", type=int, default=500)
    ap.add_argument("--every", type=int, default=1, help="keep every E-th selected snapshot")
    ap.add_argument("--boot", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="also write the tables here (markdown)")
    args = ap.parse_args()
    levels = [float(v) for v in args.levels.split(",")]
    result = measure(args.data, args.reference, args.candidate, levels, args.samples,
                     args.max_per_level, args.every, args.seed)
    text = table(result, args.reference, args.candidate, levels, args.boot, args.seed)
    print(text, end="")
    if args.out:
        from pathlib import Path

        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
