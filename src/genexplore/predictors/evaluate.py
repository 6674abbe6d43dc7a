"""Evaluate map predictors on held-out test snapshots: tables, CSV and the comparison figure.

``evaluate("data/test.zarr", ["prior", "lama", "runs/lama/final"], "eval/")`` predicts every
(or at most ``max_per_level``) test snapshot at each coverage level with each model and writes

* ``results.csv``: one row per model and level (and ``all`` levels pooled) with the metrics
  of :func:`genexplore.world.metrics.prediction_metrics`, pooled over snapshots by summing their
  confusion counts, plus the inference time;
* ``results.md``: the same as Markdown tables (models x levels, one table per metric);
* ``comparison.png``: the paper's Figure 3 for one test rollout: one row per coverage level,
  columns ground truth, observed map and each model's prediction coloured correct free white,
  correct occupied black, wrongly predicted free green, wrongly predicted occupied blue;
* ``reliability.png``: the reliability diagram of every model on the unknown cells (all
  levels pooled; with ``figure``);
* ``eval_config.json``: what was evaluated, on what, with which settings.

Metrics (cells of the 200 x 200 grid; the predicted map is the observation with its unknown
cells set to "occupied" where the predicted probability is > 0.5; K samples are averaged):
accuracy over all cells and over the unknown cells; IoU and F1 of the occupied class among
the unknown cells (and IoU over all cells); the recall of buildings with no observed cell
(found when more than half of their cells are predicted occupied); the completion recall and
completion ceiling of the partly seen buildings (:mod:`genexplore.world.metrics`); the expected
calibration error of the predicted occupancy probability on the unknown cells (10 equal-width
bins, pooled over the snapshots of a level; :func:`genexplore.uncertainty.scores.calibration`: the
uncertainty signals read the probability, so how far it is from the observed frequency
matters); and the mean wall
time of one ``predict`` call per map on this machine, encoding and decoding included, with
``torch.set_num_threads(n_threads)``, and its process CPU time (summed over threads; on a
shared machine wall time also counts waiting for a core, CPU time does not).

FID (the paper's Table II; :mod:`genexplore.predictors.fid`): per level and over all levels, the
Fréchet Inception Distance between the predicted maps (thresholded as above, rendered as the
paper's grayscale images) and the ground-truth maps of the same snapshots, with ``fid_n``
images in each set; it needs the Inception of the ``metrics`` extra, and without it the
columns say "not installed". With ``fid_of="sample"`` the predicted set is instead
the *first sample* of each snapshot, thresholded on its own (how the paper's Table II scores a
generative model: one drawn map per input, not a majority vote, which smooths a sampler's
maps towards the mean); the default ``"mean"`` keeps the earlier numbers.  The ground-truth
set is featurised once per run (one forward pass per distinct map) and reused for every model
and level; that is the expensive part.  LPIPS is not computed: its AlexNet / VGG backbones
come from torchvision downloads, which this package neither needs nor can fetch offline.

Per-sample columns (:mod:`genexplore.world.sample_metrics`, where the exact definitions are),
appended after the FID columns so the earlier columns keep their order and values:
``iou_sample`` (each sample thresholded on its own, confusion counts pooled over snapshots and
samples), ``unseen_recall_any`` / ``unseen_recall_sample`` (wholly unseen buildings placed,
i.e. at least half of their cells occupied, by any of the K samples / by one sample on
average), ``unseen_precision_sample`` (components drawn in wholly unknown space that lie on a
truth building), ``diversity`` (mean pairwise disagreement of the K samples on the unknown
cells; NaN for K = 1 and for a deterministic family), ``occupied_share_sample`` /
``occupied_share_truth`` and ``n_drawn_unseen``.  They read the ``[K, H, W]`` samples that
``predict`` already returns: no prediction is added, whatever K.
"""

from __future__ import annotations

import csv
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from genexplore.core.config import check_bool, check_int
from genexplore.core.errors import InputError
from genexplore.core.fileio import atomic_path, atomic_write_text
from genexplore.world.sample_metrics import SAMPLE_COLUMNS as _SAMPLE_COLUMNS

DEFAULT_LEVELS = (0.2, 0.35, 0.5, 0.65, 0.8)
#: Columns of results.csv after the metric columns: FID and the images in each of its sets.
FID_COLUMNS = ("fid", "fid_n")
#: Columns of results.csv after model, level, n_snapshots.
METRIC_COLUMNS = (
    "accuracy_all", "accuracy_unknown", "iou_occupied_unknown", "f1_occupied_unknown",
    "iou_occupied_all", "unseen_building_recall", "n_unseen_buildings", "n_found",
    "completion_recall", "completion_ceiling", "ece_unknown", "ms_per_map", "cpu_ms_per_map",
)
#: Columns of results.csv after the FID columns: the per-sample measures.
SAMPLE_COLUMNS = _SAMPLE_COLUMNS
#: What the FID's predicted set is made of (``fid_of``).
FID_OF = ("mean", "sample")
#: (column, heading) of the Markdown tables.
TABLES = (
    ("accuracy_all", "Accuracy, all cells"),
    ("accuracy_unknown", "Accuracy, unknown cells"),
    ("iou_occupied_unknown", "IoU of the occupied class among unknown cells"),
    ("f1_occupied_unknown", "F1 of the occupied class among unknown cells"),
    ("unseen_building_recall", "Recall of wholly unseen buildings (found: > 50 % of cells predicted occupied)"),
    ("completion_recall", "Completion recall: unknown cells of partly seen buildings predicted occupied"),
    ("completion_ceiling", "Completion ceiling: share of occupied unknown cells in partly seen buildings "
                           "(the IoU of exact completion alone; same for every model)"),
    ("ece_unknown", "Expected calibration error of the occupancy probability, unknown cells "
                    "(10 bins; 0 = calibrated)"),
    ("ms_per_map", "Inference wall time per map [ms] (encode + predict + decode)"),
    ("cpu_ms_per_map", "Inference CPU time per map [ms] (all threads of this process)"),
)
#: (column, heading) of the per-sample tables (after the FID table).
SAMPLE_TABLES = (
    ("iou_sample", "Per-sample IoU of the occupied class among unknown cells (each sample "
                   "thresholded at 0.5 on its own; counts pooled over snapshots and samples)"),
    ("unseen_recall_any", "Wholly unseen buildings placed by at least one of the K samples "
                          "(placed: >= 50 % of its cells occupied in the sample)"),
    ("unseen_recall_sample", "Wholly unseen buildings placed, mean over the K samples"),
    ("unseen_precision_sample", "Precision of what samples draw in wholly unknown space: share of "
                                "occupied components touching no observed cell that lie on a "
                                "truth building with >= 50 % of their cells"),
    ("n_drawn_unseen", "Components drawn in wholly unknown space (the precision's denominator; "
                       "summed over samples)"),
    ("diversity", "Diversity: mean pairwise disagreement of the K samples on the unknown cells "
                  "(n/a: K = 1 or a deterministic model)"),
    ("occupied_share_sample", "Occupied share of the unknown cells, samples"),
    ("occupied_share_truth", "Occupied share of the unknown cells, truth (same for every model)"),
)
FOOTNOTE = (
    "Predicted map = observation with unknown cells set occupied where p > 0.5; counts pooled "
    "over all snapshots of a level. LPIPS (one of the paper's metrics) is not reported: its "
    "AlexNet/VGG backbones come from torchvision downloads that cannot be obtained offline "
    "here, and a random backbone would not measure what its name says."
)
FID_TITLE = ("FID of the predicted maps against the ground-truth maps of the same snapshots "
             "(Inception-v3 pool features of the paper's grayscale map images; lower is better)")
FID_TITLE_SAMPLE = ("FID of the first sample of each snapshot (thresholded on its own) against "
                    "the ground-truth maps of the same snapshots (Inception-v3 pool features of "
                    "the paper's grayscale map images; lower is better)")
FID_NOTE = (
    "FID cells: value (N = images in each of the two sets); * marks N < {min_n}, where FID is "
    "biased upwards (its expectation falls roughly as 1/N), so such values compare only with "
    "values at the same N, not with the paper's. \"not installed\": the Inception of the "
    "metrics extra is missing (pip install -e \".[metrics]\")."
)


@dataclass(frozen=True)
class EvalResult:
    out_dir: Path
    rows: list[dict[str, Any]]
    csv_path: Path
    markdown_path: Path
    figure_path: Path | None


def _label(spec: str, predictor: Any, taken: set[str]) -> str:
    """The table label of a model: its name, or ``family:folder`` for a checkpoint folder.

    Names are recognised through the registry's public check, which loads the installed
    plug-ins first, so a plug-in's name is a name even before anything else loaded them.
    """
    from genexplore.predictors.registry import is_predictor_name

    if is_predictor_name(spec):
        label = spec
    else:
        path = Path(spec)
        tail = path.parent.name if path.name == "final" else path.name
        label = f"{predictor.name}:{tail}"
    base, i = label, 2
    while label in taken:
        label, i = f"{base}#{i}", i + 1
    taken.add(label)
    return label


def select_rows(store: Any, split: str, level: float, max_per_level: int | None,
                seed: int) -> np.ndarray:
    """The test rows of one level: all, or a seeded random subset of ``max_per_level`` (sorted)."""
    rows = store.index(split, levels=[level])
    if max_per_level is not None and len(rows) > max_per_level:
        rng = np.random.default_rng(np.random.SeedSequence([seed, int(round(level * 1000))]))
        rows = rows[np.sort(rng.choice(len(rows), size=max_per_level, replace=False))]
    return rows


#: The most samples per prediction an evaluation draws (the mission's own limit).
MAX_EVAL_SAMPLES = 256


def evaluate(
    data_path: str | Path,
    models: Sequence[str | Path],
    out_dir: str | Path,
    *,
    levels: Sequence[float] = DEFAULT_LEVELS,
    max_per_level: int | None = None,
    n_threads: int = 2,
    n_samples: int = 1,
    split: str = "test",
    seed: int = 0,
    figure: bool = True,
    progress: bool = True,
    fid: bool | None = None,
    fid_model: Any = None,
    fid_batch_size: int = 16,
    fid_of: str = "mean",
) -> EvalResult:
    """Evaluate ``models`` (names, ``"default"`` or checkpoint folders) on ``split`` of the store.

    ``max_per_level`` caps the snapshots per level (a seeded random subset); ``n_samples`` is
    the samples per prediction (averaged before thresholding). ``fid``: compute FID (None:
    when the Inception of the metrics extra is installed; False: columns say "not computed";
    True without the extra or a ``fid_model``: columns say "not installed").
    ``fid_model`` replaces the shipped Inception by any callable mapping an
    :func:`genexplore.predictors.fid.inception_batch` to [N, D] features (tests use a tiny one).
    ``fid_of``: ``"mean"`` (the thresholded mean of the K samples, the earlier default) or
    ``"sample"`` (the first sample of each snapshot, as the paper scores a generative model).
    """
    from tqdm.auto import tqdm

    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors.data import iter_rows
    from genexplore.predictors.registry import load_predictor
    from genexplore.uncertainty.scores import calibration, pool_calibration
    from genexplore.world.grid import OCCUPIED, UNKNOWN
    from genexplore.world.metrics import pool_prediction_metrics, prediction_metrics
    from genexplore.world.sample_metrics import pool_sample_metrics, sample_metrics

    if not models:
        raise InputError("evaluate needs at least one model")
    if max_per_level is not None:
        max_per_level = check_int("max_per_level", max_per_level, low=1)
    n_threads = check_int("n_threads", n_threads, low=1)
    # as many samples as a mission may draw (MissionConfig.n_samples): 100,000 would hold
    # gigabytes of [K, H, W] maps for one snapshot
    n_samples = check_int("n_samples", n_samples, 1, MAX_EVAL_SAMPLES)
    seed = check_int("seed", seed, 0)
    fid_batch_size = check_int("fid_batch_size", fid_batch_size, low=1)
    if fid_of not in FID_OF:
        raise InputError(f"fid_of must be one of {', '.join(FID_OF)}, got {fid_of!r}")
    from genexplore.predictors import fid as fidlib

    if fid is not None:
        fid = check_bool("fid", fid)
    fid_state = "compute"
    if fid is False:
        fid_state = "not computed"
    elif fid_model is None and not fidlib.inception_available():
        fid_state = fidlib.NOT_INSTALLED
    store = SnapshotStore.open(data_path)
    if split not in store.splits:
        raise InputError(f"dataset store {store.path} has no split {split!r}; "
                         f"splits: {', '.join(store.splits) or 'none'}")
    store.warn_unfinished(split)  # one line: the tables have fewer snapshots per level
    levels = tuple(float(v) for v in levels)
    level_rows = {lv: select_rows(store, split, lv, max_per_level, seed) for lv in levels}
    if not any(len(r) for r in level_rows.values()):
        raise InputError(f"split {split!r} of {store.path} has no snapshots at levels {levels}")
    predictors, labels, taken = [], [], set()
    for spec in models:
        p = load_predictor(spec)
        predictors.append(p)
        labels.append(_label(str(spec), p, taken))

    import torch

    torch.set_num_threads(n_threads)
    warm = next(r for r in level_rows.values() if len(r))[:1]
    warm_snap, _ = store.read(split, warm)
    for p in predictors:  # the first call pays one-off costs (allocations, kernels)
        p.predict(warm_snap[0], n_samples=n_samples, generator=np.random.default_rng(seed))

    per: dict[tuple[str, float], list[dict[str, float]]] = {}
    times: dict[tuple[str, float], list[float]] = {}
    cpu_times: dict[tuple[str, float], list[float]] = {}
    calib: dict[tuple[str, float], list[dict[str, Any]]] = {}
    per_sample: dict[tuple[str, float], list[dict[str, float]]] = {}
    label_cache: dict[int, np.ndarray] = {}
    # FID inputs: the rendered predicted maps per (model, level), and the ground-truth maps
    # (rendered once per distinct map) with, per level, which one each snapshot shows
    pred_images: dict[tuple[str, float], list[np.ndarray]] = {}
    truth_images: list[np.ndarray] = []
    truth_key: dict[bytes, int] = {}
    truth_of: dict[float, list[int]] = {lv: [] for lv in levels}
    total = sum(len(r) for r in level_rows.values())
    with tqdm(total=total, unit="snapshot", desc="evaluate", disable=not progress,
              dynamic_ncols=True) as bar:
        for lv, rows in level_rows.items():
            for part, snaps, truths in iter_rows(store, split, rows):
                for (m, _ro, _li), snap, truth in zip(part, snaps, truths):
                    m = int(m)
                    if m not in label_cache:
                        if len(label_cache) > 64:
                            label_cache.clear()
                        label_cache[m] = store.labels(split, m)
                    if fid_state == "compute":
                        key = (hashlib.sha1(truth.tobytes()).digest()
                               + str(truth.shape).encode("ascii"))
                        if key not in truth_key:
                            truth_key[key] = len(truth_images)
                            truth_images.append(fidlib.map_image(truth))
                        truth_of[lv].append(truth_key[key])
                    for i, (p, label) in enumerate(zip(predictors, labels)):
                        gen = np.random.default_rng(np.random.SeedSequence([seed, i, m, _ro, _li]))
                        t0, c0 = time.perf_counter(), time.process_time()
                        prob = p.predict(snap, n_samples=n_samples, generator=gen)
                        times.setdefault((label, lv), []).append(time.perf_counter() - t0)
                        cpu_times.setdefault((label, lv), []).append(time.process_time() - c0)
                        per.setdefault((label, lv), []).append(
                            prediction_metrics(prob, snap, truth, label_cache[m]))
                        calib.setdefault((label, lv), []).append(
                            calibration(prob, truth == OCCUPIED, snap == UNKNOWN))
                        per_sample.setdefault((label, lv), []).append(
                            sample_metrics(prob, snap, truth, label_cache[m]))
                        if fid_state == "compute":
                            fid_map = prob if fid_of == "mean" else prob[:1]
                            pred_images.setdefault((label, lv), []).append(
                                fidlib.map_image(fidlib.predicted_cells(fid_map, snap)))
                    bar.update(1)

    fid_values = _fid_values(fid_state, fid_model, labels, levels, pred_images, truth_images,
                             truth_of, fid_batch_size, progress)
    result_rows: list[dict[str, Any]] = []
    for label, p in zip(labels, predictors):
        for lv in (*levels, "all"):
            keys = [(label, lv)] if lv != "all" else [(label, x) for x in levels]
            metrics = [row for k in keys for row in per.get(k, [])]
            if not metrics:
                continue
            pooled = pool_prediction_metrics(metrics)
            t = [x for k in keys for x in times.get(k, [])]
            row = {"model": label, "level": lv, "n_snapshots": pooled["n_snapshots"]}
            row.update({c: pooled[c] for c in METRIC_COLUMNS
                        if not c.endswith("ms_per_map") and c != "ece_unknown"})
            row["ece_unknown"] = pool_calibration(
                [c for k in keys for c in calib.get(k, [])])["ece"]
            row["ms_per_map"] = 1000.0 * float(np.mean(t))
            row["cpu_ms_per_map"] = 1000.0 * float(np.mean(
                [x for k in keys for x in cpu_times.get(k, [])]))
            row["fid"] = fid_values.get((label, lv), fid_state)
            row["fid_n"] = len(metrics)
            sampled = pool_sample_metrics(s for k in keys for s in per_sample.get(k, []))
            row.update({c: sampled[c] for c in SAMPLE_COLUMNS})
            if not getattr(p, "stochastic", False):
                row["diversity"] = float("nan")  # equal samples by contract: 0 says nothing
            result_rows.append(row)

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / "results.csv"
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["model", "level", "n_snapshots", *METRIC_COLUMNS,
                                                *FID_COLUMNS, *SAMPLE_COLUMNS])
        writer.writeheader()
        writer.writerows(result_rows)
    md_path = atomic_write_text(out_dir / "results.md", markdown_tables(
        result_rows, levels, store, split, n_threads, n_samples=n_samples, fid_of=fid_of))
    fig_path = None
    if figure:
        fig_path = comparison_figure(store, split, predictors, labels, levels,
                                     out_dir / "comparison.png", n_samples=n_samples, seed=seed)
        from genexplore.world.viz import reliability_figure

        reliability_figure(
            {lab: pool_calibration([c for lv in levels for c in calib.get((lab, lv), [])])
             for lab in labels if any(calib.get((lab, lv)) for lv in levels)},
            out_dir / "reliability.png", title="unknown cells, all levels")
    atomic_write_text(out_dir / "eval_config.json", json.dumps({
        "data": str(store.path), "split": split, "levels": list(levels),
        "max_per_level": max_per_level, "n_threads": n_threads, "n_samples": n_samples,
        "seed": seed, "fid_of": fid_of, "models": {lab: str(spec) for lab, spec in zip(labels, models)},
        "snapshots_per_level": {str(lv): int(len(r)) for lv, r in level_rows.items()},
        "fid": {"state": fid_state if fid_state != "compute" else "computed",
                "features": ("shipped Inception " + str(fidlib.inception_path())
                             if fid_model is None else repr(fid_model))
                if fid_state == "compute" else None,
                "distinct_truth_maps": len(truth_images)},
    }, indent=2) + "\n")
    return EvalResult(out_dir, result_rows, csv_path, md_path, fig_path)


def _fid_values(state: str, model: Any, labels: Sequence[str], levels: Sequence[float],
                pred_images: dict, truth_images: list, truth_of: dict, batch_size: int,
                progress: bool) -> dict[tuple[str, Any], float]:
    """FID per (model, level) and (model, "all"): features once per image, then pooled.

    Each ground-truth map is passed through the network once and its features repeated for
    every snapshot of it, so the reference set of a level has one entry per snapshot (the
    same N as the predicted set) at the cost of one forward pass per distinct map.
    """
    from genexplore.predictors import fid as fidlib

    if state != "compute" or not truth_images:
        return {}
    net = model if model is not None else fidlib.load_inception()
    truth_feats = fidlib.extract_features(np.stack(truth_images), net, batch_size=batch_size,
                                          progress=progress, desc="FID ground truth")
    out: dict[tuple[str, Any], float] = {}
    for label in labels:
        lv_present = [lv for lv in levels if pred_images.get((label, lv))]
        if not lv_present:
            continue
        stacked = np.stack([im for lv in lv_present for im in pred_images[(label, lv)]])
        feats = fidlib.extract_features(stacked, net, batch_size=batch_size, progress=progress,
                                        desc=f"FID {label}")
        splits = np.cumsum([len(pred_images[(label, lv)]) for lv in lv_present])[:-1]
        per_level = dict(zip(lv_present, np.split(feats, splits)))
        for lv in (*lv_present, "all"):
            f = feats if lv == "all" else per_level[lv]
            ref = truth_feats[[i for x in lv_present for i in truth_of[x]]] if lv == "all" \
                else truth_feats[truth_of[lv]]
            out[(label, lv)] = fidlib.fid_from_features(f, ref) if len(f) >= 2 else float("nan")
    return out


def _fid_cell(row: dict[str, Any], min_n: int) -> str:
    value, n = row.get("fid"), int(row.get("fid_n", 0) or 0)
    if isinstance(value, str):
        return value
    if value is None or np.isnan(value):
        return f"n/a (N={n})"
    return f"{value:.2f} (N={n}{'*' if n < min_n else ''})"


def _fmt(column: str, value: float) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return "n/a"
    if column.startswith("n_"):
        return f"{int(value)}"
    if column.endswith("ms_per_map"):
        return f"{value:.1f}"
    return f"{value:.3f}"


def markdown_tables(rows: list[dict[str, Any]], levels: Sequence[float], store: Any = None,
                    split: str = "test", n_threads: int = 2, *, n_samples: int | None = None,
                    fid_of: str = "mean") -> str:
    """Markdown: one table per metric, models as rows, coverage levels (and all) as columns."""
    models = list(dict.fromkeys(r["model"] for r in rows))
    cols = [*levels, "all"]
    index = {(r["model"], r["level"]): r for r in rows}
    head = "| model | " + " | ".join(
        f"{int(round(c * 100))} %" if c != "all" else "all" for c in cols) + " |"
    sep = "| --- |" + " --- |" * len(cols)
    out = []
    if store is not None:
        n = {c: index.get((models[0], c), {}).get("n_snapshots", 0) for c in cols}
        out.append(f"Test data: `{store.path}` split `{split}`; snapshots per level: "
                   + ", ".join(f"{int(round(c * 100))} %: {n[c]}" for c in levels)
                   + f"; inference on {n_threads} CPU thread(s)"
                   + (f"; K = {n_samples} sample(s) per prediction" if n_samples else "")
                   + ".\n")

    def table(column: str, title: str) -> None:
        out.extend([f"### {title}", "", head, sep])
        for m in models:
            cells = [_fmt(column, index[(m, c)].get(column, float("nan"))) if (m, c) in index
                     else "n/a" for c in cols]
            out.append(f"| {m} | " + " | ".join(cells) + " |")
        out.append("")

    for column, title in TABLES:
        table(column, title)
    if any("fid" in r for r in rows):
        from genexplore.predictors.fid import MIN_UNBIASED_N

        out += [f"### {FID_TITLE if fid_of == 'mean' else FID_TITLE_SAMPLE}", "", head, sep]
        for m in models:
            cells = [_fid_cell(index[(m, c)], MIN_UNBIASED_N) if (m, c) in index else "n/a"
                     for c in cols]
            out.append(f"| {m} | " + " | ".join(cells) + " |")
        out += ["", FID_NOTE.format(min_n=MIN_UNBIASED_N), ""]
    if any("iou_sample" in r for r in rows):
        for column, title in SAMPLE_TABLES:
            table(column, title)
    out.append(f"Note: {FOOTNOTE}")
    return "\n".join(out) + "\n"


def comparison_figure(store: Any, split: str, predictors: Sequence[Any], labels: Sequence[str],
                      levels: Sequence[float], path: Path, *, n_samples: int = 1,
                      seed: int = 0) -> Path | None:
    """The paper's Figure 3 for the first test rollout that reached every level."""
    from genexplore.world.metrics import predicted_occupied
    from genexplore.world.viz import draw_grid, new_figure, prediction_error_image, save_figure

    stored = store.levels(split)
    level_idx = [int(np.flatnonzero(np.isclose(stored, lv))[0]) for lv in levels
                 if np.isclose(stored, lv).any()]
    if not level_idx:
        return None
    valid = store.valid(split) & store.done(split)[:, None, None]
    ok = np.argwhere(valid[:, :, level_idx].all(axis=2))
    if len(ok) == 0:
        return None
    m, ro = (int(v) for v in ok[0])
    idx = np.array([[m, ro, li] for li in level_idx], np.int64)
    snaps, truths = store.read(split, idx)
    ncols = 2 + len(predictors)
    fig, axes = new_figure(len(idx), ncols, size_in=(2.2 * ncols, 2.2 * len(idx)))
    axes = np.atleast_2d(axes)
    for r, (snap, truth, li) in enumerate(zip(snaps, truths, level_idx)):
        draw_grid(axes[r, 0], truth, title="ground truth" if r == 0 else None, axis_labels=False)
        draw_grid(axes[r, 1], snap, title="observed" if r == 0 else None, axis_labels=False)
        axes[r, 0].set_ylabel(f"{stored[li] * 100:.0f} %")
        for c, (p, label) in enumerate(zip(predictors, labels)):
            gen = np.random.default_rng(np.random.SeedSequence([seed, c, m, ro, li]))
            prob = p.predict(snap, n_samples=n_samples, generator=gen)
            rgb = prediction_error_image(predicted_occupied(prob, snap), truth)
            ax = axes[r, 2 + c]
            ax.imshow(rgb, origin="lower", interpolation="nearest")
            if r == 0:
                ax.set_title(label)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"{split} map {m}, rollout {ro}: white/black correct free/occupied, "
                 "green wrongly free, blue wrongly occupied", fontsize=8)
    return save_figure(fig, path)
