"""Figures of the exploration experiment, built from saved trial logs.

* :func:`results_figure`: the paper's Figure 4: explored fraction (top) and predicted-map
  accuracy (bottom) over time, median over trials with the interquartile range shaded, one
  colour per reward; dashed lines at the observed-only thresholds 90/98/99.6 % explored (the
  coverage at which counting unknown cells as a 50 % guess gives 95/99/99.8 % accuracy) and
  at the predicted-map thresholds 95/99/99.8 % (solid: over the observable cells, the
  project's convention; dotted: over all cells).
* :func:`entropy_figure`: the paper's Figures 1-2: team map with robot paths and tasks (top)
  and the trial's uncertainty signal (bottom, darker = higher) at 20/35/50 % explored.
* :func:`animation`: a GIF of one trial: team map with the entropy overlay and the robots.
* :func:`team_size_figure`: the team-size sweep's time to each threshold against team size
  (the numbers of :func:`genexplore.experiment.tables.team_size_rows`).

A trial that ended before the time cap (full coverage) keeps its last values to the end of the
common time axis, so medians are not taken over a shrinking set of trials.  The quantities and
thresholds drawn are those of the tables (:mod:`genexplore.experiment.tables`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from genexplore.core.errors import InputError
from genexplore.experiment.style import reward_colours, reward_label
from genexplore.experiment.tables import OBSERVED, PREDICTED, PREDICTED_ALL, team_size_rows
from genexplore.mission import TrialLog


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
