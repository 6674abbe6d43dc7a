"""Figures of the exploration experiment, built from saved trial logs.

* :func:`results_figure`: the paper's Figure 4: explored fraction (top) and predicted-map
  accuracy (bottom) over time, median over trials with the interquartile range shaded, one
  colour per reward; dashed lines at the observed-only thresholds 90/98/99.6 % explored (the
  coverage at which counting unknown cells as a 50 % guess gives 95/99/99.8 % accuracy) and
  at the predicted-map thresholds 95/99/99.8 % (solid: over the observable cells, the
  project's convention; dotted: over all cells).
* :func:`entropy_figure`: the paper's Figures 1-2: team map with robot paths and tasks (top)
  and the trial's uncertainty signal (bottom, darker = higher, with a colour bar in bits) at
  20/35/50 % explored, on axes in metres, each panel shaped like the map (a wide map gives a
  wide, low figure rather than square panels half blank).
* :func:`animation`: a GIF of one trial: team map with the entropy overlay, the robots as
  outlined discs whose radius grows with the frame, and the simulated time in a corner.
* :func:`team_size_figure`: the team-size sweep's time to each threshold against team size
  (the numbers of :func:`genexplore.experiment.tables.team_size_rows`).

A trial that ended before the time cap (full coverage) keeps its last values to the end of the
common time axis, so medians are not taken over a shrinking set of trials.  The quantities and
thresholds drawn are those of the tables (:mod:`genexplore.experiment.tables`).  The labels of
the threshold lines sit in the right margin; two thresholds close together (98 and 99.6 %
explored) would print on top of each other, so the labels are moved apart to at least one line
of text once the layout is known (:func:`spread_positions`), each staying as near its line as
it can.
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
        ax.set_ylabel(f"{label} [%]")
        ax.grid(alpha=0.3)
    top.set_title("observed-only thresholds: 90 / 98 / 99.6 % explored (= 95 / 99 / 99.8 % accuracy)",
                  fontsize=8)
    bottom.set_title("solid: over the observable cells; dotted: over all cells", fontsize=8)
    bottom.set_ylim(bottom=max(0.0, min(bottom.get_ylim()[0], 85.0)), top=100.2)
    bottom.set_xlabel("time [s]")
    top.legend(loc="lower right", fontsize=8)
    _threshold_labels(fig, [(top, OBSERVED[2]), (bottom, PREDICTED[2])])
    return fig


#: Font size of the threshold labels (points) and the least distance between two of them.
THRESHOLD_LABEL_PT = 7.0
THRESHOLD_LABEL_GAP_PT = 1.4 * THRESHOLD_LABEL_PT


def spread_positions(ys: Sequence[float], gap: float) -> np.ndarray:
    """Positions near ``ys`` at least ``gap`` apart, in the same order: labels that would
    overlap are gathered into a block, ``gap`` apart and centred on the mean of their wanted
    positions, and blocks that then overlap are merged the same way."""
    ys = np.asarray(ys, dtype=np.float64)
    order = np.argsort(ys, kind="stable")
    blocks: list[list[int]] = []  # indices into order, each block a run of neighbours

    def start(block: list[int]) -> float:
        return float(np.mean(ys[order[block]])) - gap * (len(block) - 1) / 2

    for k in range(len(ys)):
        blocks.append([k])
        while len(blocks) > 1 and start(blocks[-1]) < start(blocks[-2]) + gap * len(blocks[-2]):
            blocks[-2:] = [blocks[-2] + blocks[-1]]
    out = np.empty_like(ys)
    for block in blocks:
        first = start(block)
        for j, k in enumerate(block):
            out[order[k]] = first + j * gap
    return out


def _threshold_labels(fig, panels: Sequence[tuple]) -> None:
    """Label each panel's threshold lines (fractions) in the right margin, moved apart where
    they would overlap.  The labels are placed first and the layout run, so the margin makes
    room for them; then their vertical offsets are set from the lines' final positions (only
    vertical moves: the margin's width does not change)."""
    placed = []
    for ax, thresholds in panels:
        labels = [ax.annotate(f"{100 * th:g} %", xy=(1.0, 100 * th), xycoords=("axes fraction", "data"),
                              xytext=(2, 0), textcoords="offset points", va="center",
                              fontsize=THRESHOLD_LABEL_PT) for th in thresholds]
        placed.append((ax, labels))
    fig.draw_without_rendering()
    pt_per_px = 72.0 / fig.dpi
    for ax, labels in placed:
        ys = [ax.transData.transform((0.0, label.xy[1]))[1] * pt_per_px for label in labels]
        for label, y, y_new in zip(labels, ys, spread_positions(ys, THRESHOLD_LABEL_GAP_PT)):
            label.xyann = (2.0, y_new - y)


#: Largest width (inches) of the entropy figure's panels together, the largest height of a
#: panel, and the least width of one (its title must fit).
ENTROPY_FIGURE_WIDTH_IN = 10.0
ENTROPY_PANEL_MAX_HEIGHT_IN = 4.0
ENTROPY_PANEL_MIN_WIDTH_IN = 2.0


def entropy_panel_size(shape: tuple[int, int], n_panels: int) -> tuple[float, float]:
    """(width, height) in inches of one panel of :func:`entropy_figure` for a map of ``shape``
    cells (rows, columns): the map's aspect, the panels of a row together at most
    :data:`ENTROPY_FIGURE_WIDTH_IN` wide (3.2 in each for three or fewer), each at most
    :data:`ENTROPY_PANEL_MAX_HEIGHT_IN` high unless that would make it narrower than
    :data:`ENTROPY_PANEL_MIN_WIDTH_IN`."""
    h, w = shape
    width = min(3.2, ENTROPY_FIGURE_WIDTH_IN / max(n_panels, 1))
    if width * h / w > ENTROPY_PANEL_MAX_HEIGHT_IN:
        width = max(ENTROPY_PANEL_MIN_WIDTH_IN, ENTROPY_PANEL_MAX_HEIGHT_IN * w / h)
    return width, width * h / w


def entropy_figure(log: TrialLog, path: str | Path) -> Path:
    """Top: team map, robot paths so far and tasks (green squares); bottom: the uncertainty
    signal in bits (dark = high) with its colour bar; axes in metres."""
    from genexplore.world.viz import save_figure

    return save_figure(build_entropy_figure(log), path)


def build_entropy_figure(log: TrialLog):
    """The figure of :func:`entropy_figure`, one column per snapshot."""
    from genexplore.world.grid import OccupancyGrid
    from genexplore.world.viz import draw_grid, draw_paths, new_figure

    keys = list(log.snapshots)
    if not keys:
        raise InputError("trial log has no snapshots (it never reached the first snapshot coverage)")
    shape = np.asarray(log.snapshots[keys[0]]["cells"]).shape
    panel_w, panel_h = entropy_panel_size(shape, len(keys))
    # room for the titles, the tick and axis labels and the colour bar
    fig, axes = new_figure(2, len(keys), size_in=(panel_w * len(keys) + 1.2, 2 * panel_h + 0.85))
    axes = np.asarray(axes).reshape(2, len(keys))
    image = None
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
        ax = axes[1, col]
        (ox, oy), (w, h) = grid.origin_m, grid.size_m
        image = ax.imshow(np.asarray(snap["entropy"]), origin="lower", cmap="gray_r", vmin=0.0, vmax=1.0,
                          extent=(ox, ox + w, oy, oy + h), interpolation="nearest")
        ax.set_title(f"uncertainty: {log.config.entropy.signal} signal", fontsize=8)
        ax.set_xlabel("x [m]", fontsize=8)
        for row in (0, 1):
            ax = axes[row, col]
            ax.tick_params(labelsize=7, labelbottom=row == 1, labelleft=col == 0)
            if col == 0:
                ax.set_ylabel("y [m]", fontsize=8)
    # the bar beside the last panel, in its axes' coordinates: as high as the map drawn, which
    # a bar beside the whole row would not be (the panels keep the map's aspect)
    bar = fig.colorbar(image, cax=axes[1, -1].inset_axes([1.04, 0.0, 0.05, 1.0]))
    bar.set_label("bits", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    return fig


#: Radius of a robot in an animation frame, as a share of the frame's longest side (at least
#: :data:`MIN_ROBOT_RADIUS_PX`): 6 pixels on a 400-pixel frame, a disc one can follow.
ROBOT_RADIUS_SHARE = 0.015
MIN_ROBOT_RADIUS_PX = 3


def frame_rgb(cells: np.ndarray, entropy_u8: np.ndarray, positions_m: np.ndarray,
              resolution_m: float, origin_m: Sequence[float], scale: int = 2,
              time_s: float | None = None) -> np.ndarray:
    """One animation frame: team map (gray/white/black) with entropy tinted in, each robot a disc
    in its colour ringed in black (radius :data:`ROBOT_RADIUS_SHARE` of the frame's longest
    side), and with ``time_s`` the simulated time in the top left corner."""
    from genexplore.world.viz import STATE_RGB, robot_colours

    rgb = STATE_RGB[cells].astype(np.float32)
    alpha = (entropy_u8.astype(np.float32) / 255.0)[..., None] * 0.85
    tint = np.array([200.0, 30.0, 160.0], dtype=np.float32)
    rgb = rgb * (1 - alpha) + tint * alpha
    img = np.repeat(np.repeat(rgb.astype(np.uint8), scale, axis=0), scale, axis=1)
    h, w = img.shape[:2]
    radius = max(MIN_ROBOT_RADIUS_PX, round(ROBOT_RADIUS_SHARE * max(h, w)))
    ring = max(1, radius // 4)
    for (x, y), colour in zip(positions_m, robot_colours(len(positions_m))):
        c = (x - origin_m[0]) / resolution_m * scale
        r = (y - origin_m[1]) / resolution_m * scale
        r0, r1 = max(int(r) - radius - 1, 0), min(int(r) + radius + 2, h)
        c0, c1 = max(int(c) - radius - 1, 0), min(int(c) + radius + 2, w)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        dist = np.hypot(rr + 0.5 - r, cc + 0.5 - c)
        patch = img[r0:r1, c0:c1]
        patch[dist <= radius] = 0  # the black ring
        patch[dist <= radius - ring] = (np.array(colour[:3]) * 255).astype(np.uint8)
    img = img[::-1].copy()  # row 0 at the bottom of the picture
    if time_s is not None:
        img = _draw_time(img, float(time_s))
    return img


def _draw_time(img: np.ndarray, time_s: float) -> np.ndarray:
    """``img`` with "t = 12.5 s" in white on a dark box in its top left corner, the text's
    height about 1/25 of the frame's longest side (at least 10 pixels)."""
    from PIL import Image, ImageDraw, ImageFont

    size = max(10, round(max(img.shape[:2]) / 25))
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        font = ImageFont.load_default()
    picture = Image.fromarray(img)
    draw = ImageDraw.Draw(picture)
    text = f"t = {time_s:.1f} s"
    pad = max(2, size // 4)
    x0, y0, x1, y1 = draw.textbbox((pad, pad), text, font=font)
    draw.rectangle((0, 0, x1 + pad, y1 + pad), fill=(30, 30, 30))
    draw.text((pad, pad), text, fill=(255, 255, 255), font=font)
    return np.asarray(picture)


#: The longest side of an animation frame in pixels: a 2,000-cell plan drawn at 2 pixels a
#: cell would give frames of 4,000 pixels and a GIF that takes minutes to write.
MAX_FRAME_PIXELS = 800
#: The longest side a small map's frames are enlarged to (whole pixels a cell): a 40 m town
#: drawn at 2 pixels a cell would be a 160-pixel GIF, too small to follow a robot in.
MIN_FRAME_PIXELS = 400


def frame_scale(side: int) -> tuple[int, int]:
    """``(step, scale)`` of an animation of a map whose longest side is ``side`` cells: every
    ``step``-th cell is drawn as ``scale`` x ``scale`` pixels.  A map up to
    :data:`MAX_FRAME_PIXELS` / 2 cells a side is drawn at 2 pixels a cell (a 100 m town: 400
    pixels) or more, up to :data:`MIN_FRAME_PIXELS` (a 40 m town: 5 pixels a cell); a larger
    one at 1 pixel a cell, taking every k-th cell so that a frame's longest side stays within
    :data:`MAX_FRAME_PIXELS`."""
    step = max(1, math.ceil(side / MAX_FRAME_PIXELS))
    if 2 * side > MAX_FRAME_PIXELS:
        return step, 1
    return step, max(2, min(math.ceil(MIN_FRAME_PIXELS / side), MAX_FRAME_PIXELS // side))


def animation(log: TrialLog, path: str | Path, fps: float = 8.0) -> Path:
    """GIF of the trial's recorded frames (``MissionConfig.frame_period_s`` > 0), drawn at
    :func:`frame_scale`, each with its simulated time when the log records it."""
    from genexplore.world.viz import save_gif

    if not log.frames:
        raise InputError("trial log has no animation frames (run it with frame_period_s > 0)")
    f = log.frames
    step, scale = frame_scale(max(f["cells"].shape[1:]))
    times = f.get("time_s")
    frames = [frame_rgb(f["cells"][k][::step, ::step], f["entropy"][k][::step, ::step], f["positions_m"][k],
                        log.resolution_m * step, log.origin_m, scale=scale,
                        time_s=None if times is None else float(times[k]))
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
