"""How well an uncertainty signal points at the prediction's errors, scored on saved trial logs.

The question a generative-entropy reward relies on: does the signal send the robots where the
predicted map is wrong?  At every snapshot of a trial (:attr:`genexplore.mission.TrialLog.snapshots`,
e.g. 20 / 35 / 50 % explored) each signal stored there (``signal/<name>``) and the one that drove
the reward (the snapshot's ``entropy``, labelled :data:`DRIVER`) is scored as a detector of

    *wrong* = ``(prediction >= 0.5) != (truth == OCCUPIED)``

over the cells the robots still had to find: unknown in the snapshot's team map and observable
(:func:`genexplore.world.grid.observable_mask`, the cells the accuracy metric counts).  Known cells
are left out because the predicted map takes them from the observation, so no signal could be
wrong or right about them.  The threshold ``>= 0.5`` is the ``oracle`` signal's
(:class:`genexplore.uncertainty.signals.OracleError`), so the oracle scores AUROC 1 by construction.

The scores are AUROC and average precision (:func:`genexplore.uncertainty.scores.uncertainty_scores`,
scikit-learn): AUROC 0.5 is a random signal, and the AP of a random signal is the share of
wrong cells.  Beside them, the calibration of ``prediction`` on the same cells
(:func:`genexplore.uncertainty.scores.calibration`: expected calibration error and reliability bins that
pool exactly over trials).  The ``oracle`` reads the ground truth, so it is an upper bound, not
a signal a robot could have; it is labelled so wherever it is printed (:func:`signal_label`).

Across trials, means come with a 95 % percentile-bootstrap interval over the trials
(:func:`bootstrap_interval`, scipy's ``bootstrap`` on a fixed-seed numpy Generator, so the
tables are the same on every rebuild).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from genexplore.core.errors import DataError
from genexplore.experiment.stats import BOOTSTRAP_SEED, N_RESAMPLES, bootstrap_interval, trial_index

#: The label of the signal that drove the reward (the snapshot's ``entropy`` field).
DRIVER = "driver"
#: The signal that reads the ground truth.
ORACLE = "oracle"
ORACLE_NOTE = "ground-truth upper bound"
#: Reliability bins (equal width on [0, 1]).
N_BINS = 10

COLUMNS = ("setting", "trial", "level", "explored", "time_s", "signal", "driver_signal", "note",
           "auroc", "ap", "n_cells", "n_wrong", "prevalence", "ece")


def signal_label(signal: str, driver_signal: str | None = None) -> str:
    """How a signal is named in a printed table: the oracle as a ground-truth upper bound, the
    driver with the name of the signal it was."""
    if signal == ORACLE:
        return f"{ORACLE} ({ORACLE_NOTE})"
    if signal == DRIVER and driver_signal:
        suffix = f", {ORACLE_NOTE}" if driver_signal == ORACLE else ""
        return f"{DRIVER} ({driver_signal}{suffix})"
    return signal


def scored_cells(log: Any, snap: dict[str, np.ndarray], level: str,
                 observable: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mask, wrong, truth_occupied)`` of one snapshot: the unknown observable cells, where the
    latest prediction is wrong, and the true occupancy."""
    from genexplore.world.grid import OCCUPIED, UNKNOWN, observable_mask

    truth = np.asarray(log.truth)
    if observable is None:
        observable = observable_mask(truth)
    for name in ("cells", "prediction"):
        if name not in snap:
            raise DataError(f"snapshot {level} has no {name!r} array")
        if np.shape(snap[name]) != truth.shape:
            raise DataError(f"snapshot {level}: {name} has shape {np.shape(snap[name])}, "
                            f"the truth {truth.shape}")
    occupied = truth == OCCUPIED
    mask = (np.asarray(snap["cells"]) == UNKNOWN) & observable
    wrong = (np.asarray(snap["prediction"], dtype=np.float64) >= 0.5) != occupied
    return mask, wrong, occupied


def _signals(log: Any, snap: dict[str, np.ndarray]) -> list[tuple[str, np.ndarray]]:
    out = [(DRIVER, snap["entropy"])] if "entropy" in snap else []
    out += [(key.split("/", 1)[1], arr) for key, arr in snap.items() if key.startswith("signal/")]
    return out


def _driver_signal(log: Any) -> str | None:
    entropy = getattr(getattr(log, "config", None), "entropy", None)
    return getattr(entropy, "signal", None)


def score_trial(log: Any, *, setting: str = "", trial: int = 0) -> list[dict[str, Any]]:
    """One row per snapshot level and signal (the driver first, then every ``signal/<name>``):
    AUROC, AP, scored and wrong cells, their share (the AP of a random signal) and the ECE of
    the prediction on the level's cells (the same for every signal of a level)."""
    from genexplore.uncertainty.scores import calibration, uncertainty_scores
    from genexplore.world.grid import observable_mask

    rows: list[dict[str, Any]] = []
    observable = observable_mask(np.asarray(log.truth))
    driver = _driver_signal(log)
    for level, snap in log.snapshots.items():
        mask, wrong, occupied = scored_cells(log, snap, level, observable)
        ece = calibration(snap["prediction"], occupied, mask, n_bins=N_BINS)["ece"]
        driver_scores = None
        for name, signal in _signals(log, snap):
            if np.shape(signal) != mask.shape:
                raise DataError(f"snapshot {level}: signal {name} has shape {np.shape(signal)}, "
                                f"the truth {mask.shape}")
            if name == driver and driver_scores is not None and np.array_equal(signal, snap["entropy"]):
                s = driver_scores  # the driver is this signal: scored once (sklearn is the cost)
            else:
                s = uncertainty_scores(np.asarray(signal), wrong, mask)
            if name == DRIVER:
                driver_scores = s
            is_oracle = name == ORACLE or (name == DRIVER and driver == ORACLE)
            rows.append({
                "setting": setting, "trial": int(trial), "level": level,
                "explored": float(snap.get("explored", math.nan)),
                "time_s": float(snap.get("time_s", math.nan)),
                "signal": name, "driver_signal": driver or "",
                "note": ORACLE_NOTE if is_oracle else "",
                "auroc": s["auroc"], "ap": s["average_precision"], "n_cells": s["n"],
                "n_wrong": s["n_wrong"], "prevalence": s["prevalence"], "ece": ece,
            })
    return rows


def calibrate_trial(log: Any) -> dict[str, dict[str, Any]]:
    """Per snapshot level, :func:`genexplore.uncertainty.scores.calibration` of the prediction on the
    unknown observable cells (with the per-bin sums that pool over trials)."""
    from genexplore.uncertainty.scores import calibration
    from genexplore.world.grid import observable_mask

    observable = observable_mask(np.asarray(log.truth))
    out = {}
    for level, snap in log.snapshots.items():
        mask, _, occupied = scored_cells(log, snap, level, observable)
        out[level] = calibration(snap["prediction"], occupied, mask, n_bins=N_BINS)
    return out


@dataclass
class CalibrationSummary:
    """``per_trial``: a DataFrame (setting, trial, level, ece, n_cells); ``pooled``:
    ``{(setting, level): calibration}`` pooled over the trials
    (:func:`genexplore.uncertainty.scores.pool_calibration`, exact: the per-bin sums are added)."""

    per_trial: Any
    pooled: dict[tuple[str, str], dict[str, Any]]


def score_experiment(logs: dict[str, Sequence[Any]]) -> tuple[Any, CalibrationSummary]:
    """Score every trial of every setting: the rows of :func:`score_trial` as a DataFrame
    (columns :data:`COLUMNS`) and the prediction's calibration (:class:`CalibrationSummary`)."""
    import pandas as pd

    from genexplore.uncertainty.scores import pool_calibration

    rows: list[dict[str, Any]] = []
    cal_rows: list[dict[str, Any]] = []
    per_level: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for setting, runs in logs.items():
        for position, log in enumerate(runs):
            trial = trial_index(log, position)
            rows += score_trial(log, setting=setting, trial=trial)
            for level, calib in calibrate_trial(log).items():
                per_level.setdefault((setting, level), []).append(calib)
                cal_rows.append({"setting": setting, "trial": trial, "level": level,
                                 "ece": calib["ece"], "n_cells": calib["n"]})
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    per_trial = pd.DataFrame(cal_rows, columns=["setting", "trial", "level", "ece", "n_cells"])
    pooled = {key: pool_calibration(cals) for key, cals in per_level.items()}
    return frame, CalibrationSummary(per_trial=per_trial, pooled=pooled)


def summarize(frame: Any) -> Any:
    """Per (setting, signal, level): trials scored, mean AUROC / AP with their bootstrap
    intervals over trials, and the mean share of wrong cells (the AP of a random signal)."""
    import pandas as pd

    out = []
    for (setting, signal, level), group in frame.groupby(["setting", "signal", "level"], sort=False):
        auroc = group["auroc"].to_numpy(np.float64)
        ap = group["ap"].to_numpy(np.float64)
        ok = np.isfinite(auroc)
        a_lo, a_hi = bootstrap_interval(auroc)
        p_lo, p_hi = bootstrap_interval(ap)
        out.append({
            "setting": setting, "signal": signal, "level": level,
            "driver_signal": group["driver_signal"].iloc[0], "note": group["note"].iloc[0],
            "trials": int(ok.sum()), "of_trials": int(len(group)),
            "auroc": float(auroc[ok].mean()) if ok.any() else math.nan, "auroc_lo": a_lo, "auroc_hi": a_hi,
            "ap": float(np.nanmean(ap)) if np.isfinite(ap).any() else math.nan, "ap_lo": p_lo, "ap_hi": p_hi,
            "prevalence": float(np.nanmean(group["prevalence"])) if group["prevalence"].notna().any() else math.nan,
            "n_cells": int(group["n_cells"].sum()),
        })
    return pd.DataFrame(out)


# -- outputs -----------------------------------------------------------------------------------
def _f(v: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def _ci(lo: float, hi: float) -> str:
    return "-" if not (math.isfinite(lo) and math.isfinite(hi)) else f"{lo:.3f}-{hi:.3f}"


def _level_pct(level: str) -> str:
    try:
        return f"{100 * float(level):g} %"
    except ValueError:
        return level


def uncertainty_markdown(frame: Any, calib: CalibrationSummary) -> str:
    """The uncertainty table: AUROC by level at a glance, then per setting, signal and level
    the means with their intervals, then the prediction's calibration."""
    summary = summarize(frame) if len(frame) else None
    lines = [
        "# How well each uncertainty signal points at the prediction's errors",
        "",
        "Cells scored: unknown in the team map at the snapshot (explored fraction of the "
        "observable cells) and observable; a cell is *wrong* where the latest predicted map "
        "(occupied where p >= 0.5) differs from the truth. AUROC 0.5 and AP = share of wrong "
        "cells are a random signal. Means over trials with a 95 % percentile-bootstrap interval "
        f"over the trials ({N_RESAMPLES} resamples, fixed seed {BOOTSTRAP_SEED}; '-' for fewer "
        "than 2 trials); a trial whose scored cells are all right or all wrong has no AUROC and "
        "is left out (trials = scored / with the snapshot). `driver` is the signal that drove "
        "the reward (the trial log's entropy; its name in brackets). "
        f"`{ORACLE}` reads the ground truth: it is a {ORACLE_NOTE}, not a signal a robot has.",
        "",
    ]
    if summary is None:
        lines.append("No trial reached a snapshot level: nothing to score.")
        return "\n".join(lines) + "\n"
    levels = list(dict.fromkeys(summary["level"]))
    lines += ["## AUROC by explored fraction (mean over trials)", "",
              "| setting | signal | " + " | ".join(_level_pct(lv) for lv in levels) + " |",
              "| --- | --- | " + " | ".join("---" for _ in levels) + " |"]
    for (setting, signal), group in summary.groupby(["setting", "signal"], sort=False):
        by_level = dict(zip(group["level"], group["auroc"]))
        label = signal_label(signal, group["driver_signal"].iloc[0])
        lines.append(f"| {setting} | {label} | "
                     + " | ".join(_f(by_level.get(lv, math.nan)) for lv in levels) + " |")
    lines += ["", "## AUROC and average precision per level", "",
              "| setting | signal | level | trials | AUROC | 95 % CI | AP | 95 % CI | wrong share (random AP) |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in summary.itertuples(index=False):
        lines.append(
            f"| {r.setting} | {signal_label(r.signal, r.driver_signal)} | {_level_pct(r.level)} "
            f"| {r.trials}/{r.of_trials} | {_f(r.auroc)} | {_ci(r.auroc_lo, r.auroc_hi)} "
            f"| {_f(r.ap)} | {_ci(r.ap_lo, r.ap_hi)} | {_f(r.prevalence)} |")
    lines += ["", "## Calibration of the predicted occupancy on the same cells", "",
              f"Expected calibration error ({N_BINS} equal-width bins): pooled = from the "
              "reliability bins summed over the trials (reliability.png); mean = over the trials' "
              "own ECE with its bootstrap interval.", "",
              "| setting | level | trials | cells | ECE pooled | ECE mean | 95 % CI |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    per = calib.per_trial
    for (setting, level), group in per.groupby(["setting", "level"], sort=False):
        ece = group["ece"].to_numpy(np.float64)
        lo, hi = bootstrap_interval(ece)
        pooled = calib.pooled[(setting, level)]
        mean = float(np.nanmean(ece)) if np.isfinite(ece).any() else math.nan
        lines.append(f"| {setting} | {_level_pct(level)} | {len(group)} | {int(pooled['n'])} "
                     f"| {_f(pooled['ece'])} | {_f(mean)} | {_ci(lo, hi)} |")
    return "\n".join(lines) + "\n"


def reliability_figure(calib: CalibrationSummary, path: str | Path) -> Path:
    """One reliability diagram per snapshot level, a curve per setting (pooled over trials)."""
    from genexplore.experiment.style import reward_colours
    from genexplore.world.viz import draw_reliability, new_figure, save_figure

    colours = reward_colours(list(dict.fromkeys(setting for setting, _ in calib.pooled)))
    levels = list(dict.fromkeys(level for _, level in calib.pooled)) or ["-"]
    fig, axes = new_figure(1, len(levels), size_in=(3.6 * len(levels), 3.9))
    axes = np.atleast_1d(axes)
    for ax, level in zip(axes, levels):
        drawn = False
        for (setting, lv), pooled in calib.pooled.items():
            if lv == level and pooled["n"]:
                ax.set_prop_cycle(color=[colours[setting]])  # the results figure's colour
                draw_reliability(ax, pooled, label=setting,
                                 title=f"{_level_pct(level)} explored: unknown observable cells")
                drawn = True
        if not drawn:
            ax.set_title(f"{_level_pct(level)} explored: no cells", fontsize=9)
        ax.title.set_fontsize(9)
    return save_figure(fig, path)


def write_uncertainty(logs: dict[str, Sequence[Any]], out: str | Path) -> list[Path]:
    """Write ``uncertainty.csv`` (one row per setting, trial, level and signal),
    ``uncertainty.md`` and ``reliability.png`` into the folder ``out``; returns their paths."""
    from genexplore.core.fileio import atomic_path, atomic_write_text

    out = Path(out)
    frame, calib = score_experiment(logs)
    csv_path, md_path, png_path = out / "uncertainty.csv", out / "uncertainty.md", out / "reliability.png"
    with atomic_path(csv_path) as tmp:
        frame.to_csv(tmp, index=False)
    atomic_write_text(md_path, uncertainty_markdown(frame, calib))
    return [csv_path, md_path, reliability_figure(calib, png_path)]
