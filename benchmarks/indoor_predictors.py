"""Predictors on real floor plans: unknown-cell accuracy and occupied IoU against ``prior``, paired.

For every plan given (ROS map_server YAML, any resolution), ``--rollouts`` random-waypoint walks
of 3 robots (the data engine's walk for buildings,
:func:`genexplore.datagen.robots.run_waypoint_rollout`, at the plan's own resolution, robots of
``--robot-radius-m``) are snapshotted at 20 / 35 / 50 / 65 / 80 % coverage.  Every predictor
predicts every snapshot the way a mission does (:class:`genexplore.predictors.resampled.
ResampledPredictor`: brought to 0.5 m, padded or tiled, brought back) and
:func:`genexplore.world.metrics.prediction_metrics` scores it on the unknown cells.

Statistics.  Per level, each predictor's mean over snapshots, and its paired difference against
``prior`` (the first predictor) with a 95 % percentile-bootstrap interval over the walks
((plan, rollout) units; the walks on one plan share its layout, so with few plans the interval
is optimistic about other buildings) and the share of plans whose own mean difference has the
same sign.  Snapshots are cached in ``--cache`` (one ``.npz`` per plan and rollout count), so a
second run with other predictors scores the same snapshots.

    OMP_NUM_THREADS=1 python benchmarks/indoor_predictors.py PLAN.yaml ... \\
        --predictors prior,lama,runs/plans/final --rollouts 4 --out indoor.md
"""

from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

import numpy as np

LEVELS = (0.2, 0.35, 0.5, 0.65, 0.8)
METRICS = ("accuracy_unknown", "iou_occupied_unknown")


def snapshots(plan: Path, rollouts: int, seed: int, radius_m: float, cache: Path | None):
    """``(truth cells, [(rollout, level, cells)])`` of ``plan``, from the cache when present."""
    from genexplore.datagen.robots import BounceConfig, map_field, run_waypoint_rollout
    from genexplore.robot.lidar import LidarConfig
    from genexplore.world.grid import observable_mask
    from genexplore.world.mapio import load_map

    grid = load_map(plan)
    key = hashlib.sha256(grid.cells.tobytes() + f"{rollouts},{seed},{radius_m}".encode()).hexdigest()[:12]
    path = cache / f"{plan.stem}-{key}.npz" if cache is not None else None
    if path is not None and path.exists():
        z = np.load(path)
        return grid, [(int(r), float(lv), c) for r, lv, c in zip(z["rollout"], z["level"], z["cells"])]
    bounce = BounceConfig(robot_radius_m=radius_m)
    observable = observable_mask(grid)
    field = map_field(grid, bounce, observable, starts="inside")
    out = []
    for r, child in enumerate(np.random.SeedSequence([seed, int(key, 16) % (2**32)]).spawn(rollouts)):
        ro = run_waypoint_rollout(grid, LEVELS, np.random.default_rng(child), config=bounce,
                                  lidar=LidarConfig(), observable=observable, field=field)
        out += [(r, s.level, s.cells) for s in ro.snapshots]
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, rollout=np.array([o[0] for o in out]), level=np.array([o[1] for o in out]),
                            cells=np.stack([o[2] for o in out]))
    return grid, out


def measure(plans, specs, rollouts, seed, radius_m, cache, pad_small=True):
    import torch

    from genexplore.predictors import load_predictor
    from genexplore.predictors.resampled import ResampledPredictor
    from genexplore.world.metrics import prediction_metrics

    torch.set_num_threads(1)
    rows = []  # (plan, rollout, level, spec, metric dict, seconds)
    for plan in plans:
        grid, snaps = snapshots(Path(plan), rollouts, seed, radius_m, cache)
        for spec in specs:
            pred = ResampledPredictor(load_predictor(spec), grid.resolution_m, pad_small=pad_small)
            for r, level, cells in snaps:
                t = time.perf_counter()
                prob = pred.predict(cells)[0]
                dt = time.perf_counter() - t
                m = prediction_metrics(prob, cells, grid.cells)
                rows.append((Path(plan).stem, r, level, spec, {k: m[k] for k in METRICS}, dt))
        print(f"{Path(plan).stem}: {len(snaps)} snapshots scored", flush=True)
    return rows


def table(rows, specs) -> str:
    from genexplore.experiment.stats import bootstrap_interval

    base = specs[0]
    lines = []
    for metric in METRICS:
        lines += [f"\n{metric} (%), mean over snapshots; difference to {base} [95 % bootstrap over walks], "
                  "plans with the same sign\n",
                  "| level | n | " + " | ".join(specs) + " | " + " | ".join(f"{s} - {base}" for s in specs[1:]) + " |",
                  "| --- " * (2 + len(specs) + len(specs) - 1) + "|"]
        for level in LEVELS:
            sel = {s: {(p, r): m[metric] for p, r, lv, sp, m, _ in rows if sp == s and abs(lv - level) < 1e-9}
                   for s in specs}
            keys = sorted(set.intersection(*(set(v) for v in sel.values())))
            if not keys:
                continue
            means = [100 * np.mean([sel[s][k] for k in keys]) for s in specs]
            cells = []
            for s in specs[1:]:
                d = np.array([sel[s][k] - sel[base][k] for k in keys]) * 100
                lo, hi = bootstrap_interval(d)
                plans = sorted({k[0] for k in keys})
                per_plan = [np.mean([d[i] for i, k in enumerate(keys) if k[0] == p]) for p in plans]
                same = sum(np.sign(x) == np.sign(d.mean()) for x in per_plan)
                cells.append(f"{d.mean():+.2f} [{lo:+.2f}, {hi:+.2f}] {same}/{len(plans)}")
            lines.append(f"| {level:.0%} | {len(keys)} | " + " | ".join(f"{v:.2f}" for v in means)
                         + " | " + " | ".join(cells) + " |")
    ms = {s: 1000 * np.median([dt for *_, sp, _m, dt in rows if sp == s]) for s in specs}
    lines.append("\nmedian ms per prediction: " + ", ".join(f"{s} {v:.0f}" for s, v in ms.items()))
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plans", nargs="+", help="floor plans (map YAML)")
    ap.add_argument("--predictors", default="prior,lama", help="comma-separated names or checkpoint folders; "
                    "the first is the reference")
    ap.add_argument("--rollouts", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot-radius-m", type=float, default=0.3)
    ap.add_argument("--cache", default=None, help="folder for the snapshots (reused by later runs)")
    ap.add_argument("--no-pad-small", action="store_true", help="predict small plans unpadded (for comparison)")
    ap.add_argument("--out", default=None, help="also write the tables here (markdown)")
    a = ap.parse_args()
    specs = [s for s in a.predictors.split(",") if s]
    rows = measure(a.plans, specs, a.rollouts, a.seed, a.robot_radius_m, Path(a.cache) if a.cache else None,
                   pad_small=not a.no_pad_small)
    names = ", ".join(Path(p).stem for p in a.plans)
    text = f"plans: {names}; {a.rollouts} walks each, seed {a.seed}\n" + table(rows, specs)
    print(text)
    if a.out:
        Path(a.out).write_text(text)


if __name__ == "__main__":
    main()
