"""Maps larger than a predictor's input: tiling with overlap vs downscaling the whole map.

:class:`genexplore.predictors.resampled.ResampledPredictor` predicts a map larger than the model
takes either on overlapping tiles of the training town's size (``large="tile"``) or downscaled
whole by area to fit the model (``large="downscale"``).  This script measures both on held-out
towns larger than the training ones (100 m): towns of ``--sizes-m`` at 0.5 m, explored by the
data engine's bounce walk (:func:`genexplore.datagen.robots.run_rollout`, 3 robots, 10 m lidar)
and snapshotted at 20/35/50 % coverage, and reports, per town size and pooled, the accuracy
over the unknown cells and the occupied IoU among them
(:func:`genexplore.world.metrics.prediction_metrics`, mean over snapshots), the paired difference
tile - downscale per town (mean over its snapshots) with a 95 % bootstrap interval of its mean
over towns, and the wall time of one prediction (ms per map, torch on one thread).

    PYTHONPATH=src OMP_NUM_THREADS=1 nice -n 10 python benchmarks/large_maps.py \
        --predictor lama --sizes-m 200,300 --towns 6 --out large_maps.md

The towns come from seeds ``(SEED, size, i)``, which no training or test store uses (those
derive map seeds from ``SeedSequence([seed, split_key, index])``).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

LEVELS = (0.2, 0.35, 0.5)
SEED = 20261215
MODES = ("tile", "downscale")


def snapshots(size_m: float, n_towns: int):
    """(town index, truth grid, snapshot cells) for every snapshot of ``n_towns`` towns."""
    from genexplore.core.errors import InputError
    from genexplore.datagen.robots import BounceConfig, run_rollout
    from genexplore.world.town import TownConfig, town_from_seed

    cfg = TownConfig(size_m=(size_m, size_m))
    for i in range(n_towns):
        town = town_from_seed((SEED, int(size_m), i), cfg)
        rng = np.random.default_rng(np.random.SeedSequence([SEED, int(size_m), i, 1]))
        try:
            roll = run_rollout(town.grid, LEVELS, rng, config=BounceConfig(n_robots=3))
        except InputError:  # no start for the robots in this town: leave it out
            continue
        for snap in roll.snapshots:
            yield i, town, snap.cells


def measure(predictor_name: str, sizes_m: list[float], n_towns: int) -> list[dict]:
    import torch

    from genexplore.predictors import load_predictor
    from genexplore.predictors.resampled import ResampledPredictor
    from genexplore.world.metrics import prediction_metrics

    torch.set_num_threads(1)
    inner = load_predictor(predictor_name)
    models = {m: ResampledPredictor(inner, 0.5, large=m) for m in MODES}
    rows = []
    for size in sizes_m:
        for i, town, cells in snapshots(size, n_towns):
            row = {"size_m": size, "town": i}
            for mode, model in models.items():
                t0 = time.perf_counter()
                prob = model.predict(cells, n_samples=1, generator=torch.Generator().manual_seed(0))
                row[f"{mode}_ms"] = 1e3 * (time.perf_counter() - t0)
                m = prediction_metrics(prob.mean(axis=0), cells, town.grid.cells, town.labels)
                row[f"{mode}_acc"] = m["accuracy_unknown"]
                row[f"{mode}_iou"] = m["iou_occupied_unknown"]
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def table(rows: list[dict], predictor_name: str) -> str:
    from genexplore.experiment.uncertainty import bootstrap_interval

    def summary(part: list[dict], label: str) -> list[str]:
        towns = sorted({(r["size_m"], r["town"]) for r in part})
        out = [f"| {label} | {len(towns)} / {len(part)} "]
        for key in ("acc", "iou"):
            per_town = {m: np.array([np.mean([r[f"{m}_{key}"] for r in part if (r["size_m"], r["town"]) == t])
                                     for t in towns]) for m in MODES}
            diff = per_town["tile"] - per_town["downscale"]
            lo, hi = bootstrap_interval(diff)
            out.append(f"| {100 * per_town['tile'].mean():.2f} | {100 * per_town['downscale'].mean():.2f} "
                       f"| {100 * diff.mean():+.2f} [{100 * lo:+.2f}, {100 * hi:+.2f}] ")
        ms = {m: np.median([r[f"{m}_ms"] for r in part]) for m in MODES}
        out.append(f"| {ms['tile']:.0f} | {ms['downscale']:.0f} |")
        return ["".join(out)]

    lines = [f"predictor {predictor_name}; unknown-cell accuracy and occupied IoU (%, mean over towns of the "
             "mean over their snapshots); tile - downscale: mean paired difference per town with a 95 % "
             "bootstrap interval; ms: median wall time of one prediction (one thread)", "",
             "| towns | towns / snapshots | acc tile | acc downscale | acc tile - downscale | IoU tile "
             "| IoU downscale | IoU tile - downscale | ms tile | ms downscale |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for size in sorted({r["size_m"] for r in rows}):
        lines += summary([r for r in rows if r["size_m"] == size], f"{size:g} m ({int(size / 0.5)} cells)")
    if len({r["size_m"] for r in rows}) > 1:
        lines += summary(rows, "all")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--predictor", default="lama")
    parser.add_argument("--sizes-m", default="200,300")
    parser.add_argument("--towns", type=int, default=6)
    parser.add_argument("--out", default=None, help="Markdown file for the table (default: print only)")
    args = parser.parse_args()
    rows = measure(args.predictor, [float(s) for s in args.sizes_m.split(",")], args.towns)
    text = table(rows, args.predictor)
    print(text)
    if args.out:
        from genexplore.core.fileio import atomic_write_text

        atomic_write_text(args.out, text)
        atomic_write_text(args.out + ".jsonl", "".join(json.dumps(r) + "\n" for r in rows))


if __name__ == "__main__":
    main()
