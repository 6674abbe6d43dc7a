"""Figures and tables of the exploration experiment, built from saved trial logs.

* :func:`results_figure`: the paper's Figure 4: explored fraction (top) and predicted-map
  accuracy (bottom) over time, median over trials with the interquartile range shaded, one
  colour per reward; dashed lines at the observed-only thresholds 90/98/99.6 % explored (the
  coverage at which counting unknown cells as a 50 % guess gives 95/99/99.8 % accuracy) and
  at the predicted-map thresholds 95/99/99.8 % (solid: over the observable cells, the
  project's convention; dotted: over all cells).
* :func:`threshold_table`: time to reach each threshold per reward (median, mean, IQR, how
  many trials reached it) for the predicted map (observable cells and all cells) and the
  observed-only map, beside the paper's figures.
* :func:`paired_rows`: for every pair of rewards and every threshold, the per-town paired
  difference of the time to reach it (trials are paired by trial index: the same town and
  starts for every reward), its median with a bootstrap interval, the Wilcoxon signed-rank
  p-value and the ratio of medians; written under the threshold table and to
  ``thresholds_paired.csv``.
* :func:`entropy_figure`: the paper's Figures 1-2: team map with robot paths and tasks (top)
  and the trial's uncertainty signal (bottom, darker = higher) at 20/35/50 % explored.
* :func:`animation`: a GIF of one trial: team map with the entropy overlay and the robots.

A trial that ended before the time cap (full coverage) keeps its last values to the end of the
common time axis, so medians are not taken over a shrinking set of trials.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from genexplore.core.errors import InputError
from genexplore.core.fileio import atomic_path, atomic_write_text
from genexplore.experiment.stats import bootstrap_interval, trial_index
from genexplore.experiment.style import REWARD_COLOURS, REWARD_LABELS, reward_colours, reward_label  # noqa: F401 - part of this module's face
from genexplore.mission import TrialLog

#: (column, label, thresholds) of the two measured quantities.
PREDICTED = ("pred_acc_observable", "predicted-map accuracy", (0.95, 0.99, 0.998))
PREDICTED_ALL = ("pred_acc_all", "predicted-map accuracy (all cells)", (0.95, 0.99, 0.998))
OBSERVED = ("explored", "explored (observed-only)", (0.90, 0.98, 0.996))
#: The paper's reported times (s): (reward, quantity, threshold) -> (value, IQR or None).  The
#: paper does not say over which cells it scores the predicted map (its "roughly 90 % at the
#: start" matches the all-cells accuracy of an all-free guess), so its figures stand beside both.
_PAPER_PREDICTED = {
    ("generative", 0.998): (147.0, (141.0, 157.0)),
    ("visible", 0.998): (238.0, (204.0, 257.0)),
    ("visible", 0.95): (42.0, None),
    ("visible", 0.99): (110.0, None),
}
PAPER = {
    **{(r, col, th): v for (r, th), v in _PAPER_PREDICTED.items() for col in ("pred_acc_observable", "pred_acc_all")},
    ("visible", "explored", 0.90): (241.0, None),
}


def common_time_axis(logs: Sequence[TrialLog]) -> np.ndarray:
    """Times of the longest trial's log rows (all trials share dt and prediction period)."""
    return max((log.series["time_s"].to_numpy() for log in logs), key=len)


def resample(log: TrialLog, column: str, times: np.ndarray) -> np.ndarray:
    """``column`` at ``times`` (step-wise: the latest logged value; kept after the trial ends)."""
    t = log.series["time_s"].to_numpy()
    v = log.series[column].to_numpy(dtype=np.float64)
    idx = np.searchsorted(t, times + 1e-9, side="right") - 1
    return v[np.clip(idx, 0, len(v) - 1)]


def median_iqr(logs: Sequence[TrialLog], column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(times, median, 25th percentile, 75th percentile) of ``column`` over the trials."""
    times = common_time_axis(logs)
    values = np.stack([resample(log, column, times) for log in logs])
    q25, med, q75 = np.percentile(values, [25, 50, 75], axis=0)
    return times, med, q25, q75


def results_figure(logs: dict[str, list[TrialLog]], path: str | Path) -> Path:
    """Explored fraction (top) and predicted-map accuracy (bottom) over time, per reward."""
    from genexplore.world.viz import save_figure

    return save_figure(build_results_figure(logs), path)


def build_results_figure(logs: dict[str, list[TrialLog]]):
    """The figure of :func:`results_figure`: a curve (median) and band (IQR) per reward with
    trials, each in its own colour (:func:`reward_colours`), whatever the number of rewards."""
    from genexplore.world.viz import new_figure

    fig, (top, bottom) = new_figure(2, 1, size_in=(7.0, 7.0))
    colours = reward_colours(list(logs))
    for ax, (column, label, thresholds) in ((top, OBSERVED), (bottom, PREDICTED)):
        for reward, runs in logs.items():
            if not runs:
                continue
            times, med, q25, q75 = median_iqr(runs, column)
            colour = colours[reward]
            ax.plot(times, 100 * med, color=colour, label=f"{reward_label(reward)} (n={len(runs)})")
            ax.fill_between(times, 100 * q25, 100 * q75, color=colour, alpha=0.25, linewidth=0)
            if column == PREDICTED[0]:  # the all-cells accuracy beside it, dotted
                times, med, _, _ = median_iqr(runs, PREDICTED_ALL[0])
                ax.plot(times, 100 * med, color=colour, linestyle=":", linewidth=1.0)
        for th in thresholds:
            ax.axhline(100 * th, color="k", linestyle="--", linewidth=0.8)
            ax.annotate(f"{100 * th:g} %", xy=(1.0, 100 * th), xycoords=("axes fraction", "data"),
                        xytext=(2, 0), textcoords="offset points", va="center", fontsize=7)
        ax.set_ylabel(f"{label} [%]")
        ax.grid(alpha=0.3)
    top.set_title("observed-only thresholds: 90 / 98 / 99.6 % explored (= 95 / 99 / 99.8 % accuracy)",
                  fontsize=8)
    bottom.set_title("solid: over the observable cells; dotted: over all cells", fontsize=8)
    bottom.set_ylim(bottom=max(0.0, min(bottom.get_ylim()[0], 85.0)), top=100.2)
    bottom.set_xlabel("time [s]")
    top.legend(loc="lower right", fontsize=8)
    return fig


def threshold_rows(logs: dict[str, list[TrialLog]]) -> list[dict]:
    """One row per (reward, quantity, threshold) with the time-to-reach statistics (s)."""
    rows = []
    for reward, runs in logs.items():
        for column, label, thresholds in (PREDICTED, PREDICTED_ALL, OBSERVED):
            for th in thresholds:
                times = np.array([log.time_to_reach(column, th) for log in runs], dtype=np.float64)
                reached = times[np.isfinite(times)]
                paper = PAPER.get((reward, column, th))
                row = {
                    "reward": reward,
                    "quantity": label,
                    "threshold_pct": round(100 * th, 3),
                    "reached": int(reached.size),
                    "trials": int(len(runs)),
                    "median_s": float(np.median(reached)) if reached.size else math.nan,
                    "mean_s": float(reached.mean()) if reached.size else math.nan,
                    "q25_s": float(np.percentile(reached, 25)) if reached.size else math.nan,
                    "q75_s": float(np.percentile(reached, 75)) if reached.size else math.nan,
                    "paper_s": paper[0] if paper else math.nan,
                    "paper_iqr": f"{paper[1][0]:g}-{paper[1][1]:g}" if paper and paper[1] else "",
                }
                rows.append(row)
    return rows


#: Fewest paired towns for a Wilcoxon p-value: with 5 the exact two-sided test cannot go
#: below 0.0625 whatever the data, so a p-value would only look like evidence.
MIN_PAIRED = 6

PAIRED_COLUMNS = ("reward_a", "reward_b", "quantity", "threshold_pct", "towns", "n", "censored_a",
                  "censored_b", "median_a_s", "median_b_s", "median_diff_s", "median_diff_lo_s",
                  "median_diff_hi_s", "mean_diff_s", "wilcoxon_p", "wilcoxon_note", "ratio_of_medians")


def paired_statistics(times_a, times_b) -> dict[str, float | int | str]:
    """Paired comparison of two rewards' times to reach one threshold, town by town.

    ``times_a[i]`` and ``times_b[i]`` are the times of the same town (NaN: never reached, i.e.
    censored at the trial's end).  A town censored in either reward is left out of the
    comparison and counted (``censored_a`` / ``censored_b``; a town censored in both counts in
    both).  Over the ``n`` towns both reached: the median of the differences ``a - b`` (> 0:
    ``b`` was sooner) with a 95 % percentile-bootstrap interval of that median
    (:func:`genexplore.experiment.uncertainty.bootstrap_interval`, fixed seed), their mean, the two-sided
    Wilcoxon signed-rank p-value (``scipy.stats.wilcoxon``, zero differences dropped as in its
    default ``zero_method="wilcox"``; NaN with ``wilcoxon_note`` when ``n <`` :data:`MIN_PAIRED`
    or every difference is 0) and the ratio of the medians ``median(a) / median(b)`` over the
    same towns (> 1: ``b`` was sooner; NaN when ``median(b)`` is 0).
    """
    from scipy.stats import wilcoxon


    a = np.asarray(times_a, dtype=np.float64)
    b = np.asarray(times_b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise InputError(f"paired times must be two 1-D arrays of one length, got {a.shape} and {b.shape}")
    both = np.isfinite(a) & np.isfinite(b)
    d = a[both] - b[both]
    n = int(both.sum())
    out: dict[str, float | int | str] = {
        "towns": int(a.size), "n": n,
        "censored_a": int(np.count_nonzero(~np.isfinite(a))),
        "censored_b": int(np.count_nonzero(~np.isfinite(b))),
        "median_a_s": float(np.median(a[both])) if n else math.nan,
        "median_b_s": float(np.median(b[both])) if n else math.nan,
        "median_diff_s": float(np.median(d)) if n else math.nan,
        "median_diff_lo_s": math.nan, "median_diff_hi_s": math.nan,
        "mean_diff_s": float(d.mean()) if n else math.nan,
        "wilcoxon_p": math.nan, "wilcoxon_note": "", "ratio_of_medians": math.nan,
    }
    out["median_diff_lo_s"], out["median_diff_hi_s"] = bootstrap_interval(d, np.median)
    if n and out["median_b_s"] > 0:
        out["ratio_of_medians"] = float(out["median_a_s"] / out["median_b_s"])
    if n < MIN_PAIRED:
        out["wilcoxon_note"] = f"n < {MIN_PAIRED}"
    elif not np.any(d):
        out["wilcoxon_note"] = "all differences 0"
    else:
        out["wilcoxon_p"] = float(wilcoxon(d, alternative="two-sided").pvalue)
    return out


def _times_by_trial(runs: Sequence[TrialLog], column: str, threshold: float) -> dict[int, float]:

    return {trial_index(log, i): log.time_to_reach(column, threshold) for i, log in enumerate(runs)}


def paired_rows(logs: dict[str, list[TrialLog]]) -> list[dict]:
    """:func:`paired_statistics` for every pair of rewards (in the order given: ``a`` before
    ``b``) and every threshold of :func:`threshold_rows`, over the trials both rewards ran
    (paired by trial index: the same town and starts)."""
    import itertools

    rows = []
    for reward_a, reward_b in itertools.combinations([r for r, runs in logs.items() if runs], 2):
        for column, label, thresholds in (PREDICTED, PREDICTED_ALL, OBSERVED):
            for th in thresholds:
                ta = _times_by_trial(logs[reward_a], column, th)
                tb = _times_by_trial(logs[reward_b], column, th)
                common = sorted(set(ta) & set(tb))
                stats = paired_statistics([ta[i] for i in common], [tb[i] for i in common])
                rows.append({"reward_a": reward_a, "reward_b": reward_b, "quantity": label,
                             "threshold_pct": round(100 * th, 3), **stats})
    return rows


def paired_markdown(rows: list[dict]) -> list[str]:
    """The paired comparisons as Markdown lines (a section under the threshold table)."""
    def fmt(v: float, spec: str = ".1f") -> str:
        return "-" if not math.isfinite(v) else format(v, spec)

    lines = [
        "## Paired comparisons between rewards",
        "",
        "Every reward explores the same towns from the same starts (trial i = town i), so times "
        "are compared town by town. n: towns where both rewards reached the threshold; a town "
        "where one of them never reached it (before the end of its trial) is censored: it is "
        "counted (censored a / b) and left out of every statistic of the row. Difference: "
        "a - b in seconds (> 0: b was sooner), its median over the n towns with a 95 % "
        "percentile-bootstrap interval of the median (fixed seed). p: two-sided Wilcoxon "
        "signed-rank test on the differences (scipy; zero differences dropped); '-' when "
        f"n < {MIN_PAIRED} (the test cannot reach 0.05) or every difference is 0. "
        "Ratio: median(a) / median(b) over the same n towns (> 1: b was that many times sooner).",
        "",
    ]
    if not rows:
        return lines + ["Only one reward has trials: nothing to pair."]
    lines += [
        "| a | b | quantity | threshold | n | censored a / b | median a | median b | median a - b | 95 % CI "
        "| Wilcoxon p | median a / b |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        ci = ("-" if not math.isfinite(r["median_diff_lo_s"])
              else f"{r['median_diff_lo_s']:.1f} to {r['median_diff_hi_s']:.1f}")
        p = fmt(r["wilcoxon_p"], ".3g") if math.isfinite(r["wilcoxon_p"]) else f"- ({r['wilcoxon_note']})"
        lines.append(
            f"| {r['reward_a']} | {r['reward_b']} | {r['quantity']} | {r['threshold_pct']:g} % "
            f"| {r['n']}/{r['towns']} | {r['censored_a']} / {r['censored_b']} | {fmt(r['median_a_s'])} "
            f"| {fmt(r['median_b_s'])} | {fmt(r['median_diff_s'])} | {ci} | {p} | {fmt(r['ratio_of_medians'], '.2f')} |"
        )
    return lines


def threshold_table(logs: dict[str, list[TrialLog]], csv_path: str | Path,
                    md_path: str | Path, paired_csv_path: str | Path | None = None) -> list[Path]:
    """Write the threshold table as CSV and Markdown, with the paired comparisons
    (:func:`paired_rows`) under it and in ``paired_csv_path`` (default: ``thresholds_paired.csv``
    beside ``csv_path``); returns the three paths."""
    import pandas as pd

    rows = threshold_rows(logs)
    frame = pd.DataFrame(rows)
    with atomic_path(csv_path) as tmp:
        frame.to_csv(tmp, index=False)
    if paired_csv_path is None:
        paired_csv_path = Path(csv_path).with_name(f"{Path(csv_path).stem}_paired.csv")
    paired = paired_rows(logs)
    with atomic_path(paired_csv_path) as tmp:
        pd.DataFrame(paired, columns=list(PAIRED_COLUMNS)).to_csv(tmp, index=False)

    def fmt(v: float) -> str:
        return "-" if not math.isfinite(v) else f"{v:.1f}"

    lines = [
        "# Time to reach each accuracy threshold (s)",
        "",
        "Statistics over the trials that reached the threshold (reached / trials). "
        "Observed-only: explored fraction of the observable cells (90 / 98 / 99.6 % explored "
        "is 95 / 99 / 99.8 % accuracy counting unknown cells as a 50 % guess). "
        "Paper: Spinos et al., Section \"Results\".",
        "",
        "| reward | quantity | threshold | reached | median | mean | IQR | paper | paper IQR |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        iqr = "-" if not math.isfinite(r["q25_s"]) else f"{r['q25_s']:.1f}-{r['q75_s']:.1f}"
        lines.append(
            f"| {r['reward']} | {r['quantity']} | {r['threshold_pct']:g} % | {r['reached']}/{r['trials']} "
            f"| {fmt(r['median_s'])} | {fmt(r['mean_s'])} | {iqr} | {fmt(r['paper_s'])} | {r['paper_iqr'] or '-'} |"
        )
    lines += [""] + paired_markdown(paired)
    atomic_write_text(md_path, "\n".join(lines) + "\n")
    return [Path(csv_path), Path(md_path), Path(paired_csv_path)]


def entropy_figure(log: TrialLog, path: str | Path) -> Path:
    """Top: team map, robot paths so far and tasks (green squares); bottom: entropy (dark = high)."""
    from genexplore.world.grid import OccupancyGrid
    from genexplore.world.viz import draw_grid, draw_paths, new_figure, save_figure

    keys = list(log.snapshots)
    if not keys:
        raise InputError("trial log has no snapshots (it never reached the first snapshot coverage)")
    fig, axes = new_figure(2, len(keys), size_in=(3.2 * len(keys), 6.4))
    axes = np.asarray(axes).reshape(2, len(keys))
    for col, key in enumerate(keys):
        snap = log.snapshots[key]
        grid = OccupancyGrid(np.asarray(snap["cells"], dtype=np.uint8), log.resolution_m, log.origin_m)
        step = int(snap["step"])
        ax = axes[0, col]
        draw_grid(ax, grid, axis_labels=False)
        draw_paths(ax, [log.trajectory_m[: step + 1, i] for i in range(log.trajectory_m.shape[1])], grid,
                   linewidth=1.0)
        tasks = np.asarray(snap["tasks_m"]).reshape(-1, 2)
        if len(tasks):
            ax.plot(tasks[:, 0], tasks[:, 1], "s", color="limegreen", markersize=3,
                    markeredgecolor="darkgreen", markeredgewidth=0.4, linestyle="none")
        ax.set_title(f"{100 * float(snap['explored']):.0f} % explored, t = {float(snap['time_s']):.0f} s",
                     fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        ax = axes[1, col]
        (ox, oy), (w, h) = grid.origin_m, grid.size_m
        ax.imshow(np.asarray(snap["entropy"]), origin="lower", cmap="gray_r", vmin=0.0, vmax=1.0,
                  extent=(ox, ox + w, oy, oy + h), interpolation="nearest")
        ax.set_title(f"uncertainty: {log.config.entropy.signal} signal", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    return save_figure(fig, path)


def frame_rgb(cells: np.ndarray, entropy_u8: np.ndarray, positions_m: np.ndarray,
              resolution_m: float, origin_m: Sequence[float], scale: int = 2) -> np.ndarray:
    """One animation frame: team map (gray/white/black) with entropy tinted in, robots as dots."""
    from genexplore.world.viz import STATE_RGB, robot_colours

    rgb = STATE_RGB[cells].astype(np.float32)
    alpha = (entropy_u8.astype(np.float32) / 255.0)[..., None] * 0.85
    tint = np.array([200.0, 30.0, 160.0], dtype=np.float32)
    rgb = rgb * (1 - alpha) + tint * alpha
    img = np.repeat(np.repeat(rgb.astype(np.uint8), scale, axis=0), scale, axis=1)
    h, w = img.shape[:2]
    for (x, y), colour in zip(positions_m, robot_colours(len(positions_m))):
        c = int((x - origin_m[0]) / resolution_m * scale)
        r = int((y - origin_m[1]) / resolution_m * scale)
        img[max(r - 2, 0): min(r + 3, h), max(c - 2, 0): min(c + 3, w)] = (np.array(colour[:3]) * 255).astype(np.uint8)
    return img[::-1].copy()  # row 0 at the bottom of the picture


#: The longest side of an animation frame in pixels: a 2,000-cell plan drawn at 2 pixels a
#: cell would give frames of 4,000 pixels and a GIF that takes minutes to write.
MAX_FRAME_PIXELS = 800


def animation(log: TrialLog, path: str | Path, fps: float = 8.0) -> Path:
    """GIF of the trial's recorded frames (``MissionConfig.frame_period_s`` > 0).

    A map up to :data:`MAX_FRAME_PIXELS` / 2 cells a side is drawn at 2 pixels a cell (a
    100 m town: 400 pixels); a larger one at 1 pixel a cell, taking every k-th cell so that a
    frame's longest side stays within :data:`MAX_FRAME_PIXELS`."""
    from genexplore.world.viz import save_gif

    if not log.frames:
        raise InputError("trial log has no animation frames (run it with frame_period_s > 0)")
    f = log.frames
    side = max(f["cells"].shape[1:])
    step = max(1, math.ceil(side / MAX_FRAME_PIXELS))
    scale = 2 if 2 * side <= MAX_FRAME_PIXELS else 1
    frames = [frame_rgb(f["cells"][k][::step, ::step], f["entropy"][k][::step, ::step], f["positions_m"][k],
                        log.resolution_m * step, log.origin_m, scale=scale)
              for k in range(len(f["cells"]))]
    return save_gif(frames, path, fps=fps)


# -- team-size sweep ----------------------------------------------------------------------------
TEAM_SIZE_COLUMNS = ("robots", "reward", "quantity", "threshold_pct", "trials", "reached",
                     "median_s", "q25_s", "q75_s", "min_s", "max_s")


def _censored_quantile(times: np.ndarray, q: float) -> float:
    """The ``q`` quantile of times where NaN (never reached) counts as later than any time:
    an actual sample (``inverted_cdf``), +inf when it falls among the trials that never
    reached; so a median is 'not reached' rather than the median of the lucky trials."""
    t = np.where(np.isfinite(times), times, np.inf)
    return float(np.quantile(t, q, method="inverted_cdf"))


def team_size_rows(logs: dict[int, dict[str, list[TrialLog]]]) -> list[dict]:
    """One row per (team size, reward, quantity, threshold): the time to reach it over the
    trials (median and IQR with never-reached trials counted as later than all, see
    :func:`_censored_quantile`; inf: not reached by that share of trials)."""
    rows = []
    for n in sorted(logs):
        for reward, runs in logs[n].items():
            if not runs:
                continue
            for column, label, thresholds in (PREDICTED, PREDICTED_ALL, OBSERVED):
                for th in thresholds:
                    t = np.array([log.time_to_reach(column, th) for log in runs], dtype=np.float64)
                    reached = t[np.isfinite(t)]
                    rows.append({
                        "robots": int(n), "reward": reward, "quantity": label,
                        "threshold_pct": round(100 * th, 3), "trials": int(t.size),
                        "reached": int(reached.size),
                        "median_s": _censored_quantile(t, 0.5),
                        "q25_s": _censored_quantile(t, 0.25), "q75_s": _censored_quantile(t, 0.75),
                        "min_s": float(reached.min()) if reached.size else math.inf,
                        "max_s": float(reached.max()) if reached.size else math.nan,
                    })
    return rows


def team_size_table(logs: dict[int, dict[str, list[TrialLog]]], csv_path: str | Path,
                    md_path: str | Path) -> list[Path]:
    """:func:`team_size_rows` as CSV and Markdown (one table per quantity; returns both paths)."""
    import pandas as pd

    rows = team_size_rows(logs)
    with atomic_path(csv_path) as tmp:
        pd.DataFrame(rows, columns=list(TEAM_SIZE_COLUMNS)).to_csv(tmp, index=False)

    def fmt(v: float) -> str:
        return "not reached" if v == math.inf else ("-" if not math.isfinite(v) else f"{v:.1f}")

    lines = ["# Time to reach each accuracy threshold against team size (s)", "",
             "The same towns (or maps) and seeds for every team size: trial i of each size starts "
             "from the same cell. Median and interquartile range over the trials, a trial that "
             "never reached the threshold counted as later than every other (\"not reached\": "
             "that share of the trials did not reach it).", ""]
    for _, label, _ in (PREDICTED, PREDICTED_ALL, OBSERVED):
        part = [r for r in rows if r["quantity"] == label]
        if not part:
            continue
        lines += [f"## {label}", "", "| robots | reward | threshold | reached | median | IQR |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for r in part:
            lines.append(f"| {r['robots']} | {r['reward']} | {r['threshold_pct']:g} % | {r['reached']}/{r['trials']} "
                         f"| {fmt(r['median_s'])} | {fmt(r['q25_s'])} - {fmt(r['q75_s'])} |")
        lines.append("")
    atomic_write_text(md_path, "\n".join(lines))
    return [Path(csv_path), Path(md_path)]


def team_size_figure(logs: dict[int, dict[str, list[TrialLog]]], path: str | Path) -> Path:
    """Time to reach each threshold against team size: one panel per threshold (top row: the
    predicted map over the observable cells, 95/99/99.8 %; bottom row: explored, 90/98/99.6 %),
    one line per reward with the median over trials and the IQR as error bars (never-reached
    trials count as later than all; a median not reached is left out and the trials that
    reached are noted)."""
    from genexplore.world.viz import new_figure, save_figure

    rows = team_size_rows(logs)
    rewards = list(dict.fromkeys(r["reward"] for r in rows))
    colours = reward_colours(rewards)
    quantities = (PREDICTED, OBSERVED)
    fig, axes = new_figure(len(quantities), 3, size_in=(11.0, 6.5))
    axes = np.asarray(axes).reshape(len(quantities), 3)
    sizes = sorted(logs)
    for i, (_, label, thresholds) in enumerate(quantities):
        for j, th in enumerate(thresholds):
            ax = axes[i, j]
            for k, reward in enumerate(rewards):
                part = {r["robots"]: r for r in rows if r["reward"] == reward and r["quantity"] == label
                        and r["threshold_pct"] == round(100 * th, 3)}
                xs = [n for n in sizes if n in part and math.isfinite(part[n]["median_s"])]
                if not xs:
                    continue
                med = np.array([part[n]["median_s"] for n in xs])
                hi = np.array([part[n]["q75_s"] for n in xs])
                lo = np.array([part[n]["q25_s"] for n in xs])
                top = np.where(np.isfinite(hi), hi, med)  # an IQR end not reached: bar to the median
                offset = (k - (len(rewards) - 1) / 2) * 0.08  # side by side, not on top of each other
                x = np.array(xs, dtype=np.float64) * (1 + offset / max(len(rewards), 1))
                ax.errorbar(x, med, yerr=[med - lo, top - med], color=colours[reward], marker="o",
                            capsize=3, label=reward_label(reward))
                for n, xv, m in zip(xs, x, med):
                    r = part[n]
                    if r["reached"] < r["trials"]:
                        ax.annotate(f"{r['reached']}/{r['trials']}", (xv, m), fontsize=6,
                                    xytext=(3, 3), textcoords="offset points")
            if not ax.lines:
                ax.text(0.5, 0.5, "median not reached\nby any team size", transform=ax.transAxes,
                        ha="center", va="center", fontsize=8, color="0.4")
                ax.set_yticks([])
            ax.set_xscale("log")
            ax.set_xticks(sizes)
            ax.set_xticklabels([str(n) for n in sizes])
            ax.minorticks_off()
            ax.set_title(f"{label}: {100 * th:g} %", fontsize=8)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel("time to reach [s]")
            if i == len(quantities) - 1:
                ax.set_xlabel("robots")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        axes[0, 0].legend(handles, labels, fontsize=7, loc="upper right")
    n_trials = max((r["trials"] for r in rows), default=0)
    fig.suptitle(f"time to each threshold against team size: median and IQR over {n_trials} paired trials "
                 "(n/m: trials that reached; a size left out: fewer than half reached)", fontsize=9)
    return save_figure(fig, path)
