"""Pictures of maps, robot paths and prediction errors (matplotlib, no pyplot state).

Figures are built with :func:`new_figure` on matplotlib's Agg canvas, so nothing here needs
a display or changes the global backend; matplotlib is imported only when a picture is made.
Colours follow the paper: unknown gray, free white, occupied black; in prediction-error
images, correct free white, correct occupied black, wrongly predicted free green, wrongly
predicted occupied blue.  Grids are drawn with row 0 at the bottom (``origin="lower"``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from genexplore.core.config import check_positive
from genexplore.core.errors import InputError
from genexplore.core.fileio import atomic_path
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid, _check_cells

#: RGB of each cell state (indexed by CellState value).
STATE_RGB = np.array([[128, 128, 128], [255, 255, 255], [0, 0, 0]], dtype=np.uint8)
#: Prediction-error colours (the paper's Figure 3).
CORRECT_FREE_RGB = (255, 255, 255)
CORRECT_OCCUPIED_RGB = (0, 0, 0)
WRONG_FREE_RGB = (0, 170, 0)  # predicted free, truly occupied: green
WRONG_OCCUPIED_RGB = (0, 0, 255)  # predicted occupied, truly free: blue
UNKNOWN_TRUTH_RGB = (128, 128, 128)


def new_figure(nrows: int = 1, ncols: int = 1, *, size_in: tuple[float, float] = (5.0, 5.0),
               **subplot_kw: Any):
    """A ``(figure, axes)`` pair on an Agg canvas (``axes`` squeezed like ``plt.subplots``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size_in, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, subplot_kw=subplot_kw or None)
    return fig, axes


def grid_rgb(grid_or_cells: OccupancyGrid | np.ndarray) -> np.ndarray:
    """``uint8 [H, W, 3]`` picture of a tri-state grid (row 0 = bottom row of the map)."""
    cells = grid_or_cells.cells if isinstance(grid_or_cells, OccupancyGrid) else _check_cells(
        grid_or_cells, "grid"
    )
    return STATE_RGB[cells]


def _extent(grid_or_cells: OccupancyGrid | np.ndarray) -> tuple[float, float, float, float]:
    if isinstance(grid_or_cells, OccupancyGrid):
        (ox, oy), (w, h) = grid_or_cells.origin_m, grid_or_cells.size_m
        return (ox, ox + w, oy, oy + h)
    h, w = grid_or_cells.shape
    return (0.0, float(w), 0.0, float(h))


def draw_grid(ax, grid_or_cells: OccupancyGrid | np.ndarray, *, title: str | None = None,
              axis_labels: bool = True) -> None:
    """Draw a tri-state grid: unknown gray, free white, occupied black, row 0 at the bottom.

    An :class:`~genexplore.world.grid.OccupancyGrid` is drawn in world metres (its origin and
    resolution); a bare cell array in cell units.
    """
    ax.imshow(grid_rgb(grid_or_cells), origin="lower", extent=_extent(grid_or_cells),
              interpolation="nearest")
    metres = isinstance(grid_or_cells, OccupancyGrid)
    if axis_labels:
        ax.set_xlabel("x [m]" if metres else "column")
        ax.set_ylabel("y [m]" if metres else "row")
    if title:
        ax.set_title(title)


def robot_colours(n: int) -> list[tuple[float, float, float, float]]:
    """One distinct colour per robot (matplotlib's tab10 cycle)."""
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def draw_paths(ax, paths_m: Sequence[np.ndarray], grid: OccupancyGrid, *,
               linewidth: float = 1.5) -> None:
    """Draw robot paths (each ``[T, 2]`` of ``(x_m, y_m)``), one colour per robot.

    The paths are in ``grid``'s world frame, so draw the grid with :func:`draw_grid` on the
    :class:`~genexplore.world.grid.OccupancyGrid` (metres) first.  Starts are marked with a circle,
    ends with a triangle; the axes are kept to the map's extent.
    """
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    colours = robot_colours(len(paths_m))
    for i, (path, colour) in enumerate(zip(paths_m, colours)):
        p = np.asarray(path, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2:
            raise InputError(f"path {i} must be [T, 2] of (x_m, y_m), got shape {p.shape}")
        if len(p) == 0:
            continue
        ax.plot(p[:, 0], p[:, 1], color=colour, linewidth=linewidth, label=f"robot {i}")
        ax.plot(p[0, 0], p[0, 1], "o", color=colour, markersize=5)
        ax.plot(p[-1, 0], p[-1, 1], "^", color=colour, markersize=6)
    x0, x1, y0, y1 = _extent(grid)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)


def prediction_error_image(pred_binary: np.ndarray, truth_cells: OccupancyGrid | np.ndarray
                           ) -> np.ndarray:
    """``uint8 [H, W, 3]`` comparison of a binary prediction with the truth (paper colours).

    ``pred_binary`` is boolean (or 0/1) with True = predicted occupied; ``truth_cells`` a
    grid of :class:`~genexplore.world.grid.CellState` values.  Correct free white, correct occupied
    black, wrongly predicted free green, wrongly predicted occupied blue; cells whose truth is
    unknown gray.
    """
    truth = truth_cells.cells if isinstance(truth_cells, OccupancyGrid) else _check_cells(
        truth_cells, "truth_cells"
    )
    pred = np.asarray(pred_binary)
    if pred.shape != truth.shape:
        raise InputError(f"pred_binary shape {pred.shape} differs from truth shape {truth.shape}")
    if pred.dtype != bool:
        if not np.isin(pred, (0, 1)).all():
            raise InputError("pred_binary must be boolean or 0/1 (1 = predicted occupied)")
        pred = pred.astype(bool)
    out = np.empty(truth.shape + (3,), dtype=np.uint8)
    out[:] = UNKNOWN_TRUTH_RGB
    occ, free = truth == OCCUPIED, truth == FREE
    out[free & ~pred] = CORRECT_FREE_RGB
    out[occ & pred] = CORRECT_OCCUPIED_RGB
    out[occ & ~pred] = WRONG_FREE_RGB
    out[free & pred] = WRONG_OCCUPIED_RGB
    return out


def save_figure(fig, path: str | Path, *, dpi: int = 120, close: bool = True) -> Path:
    """Save ``fig`` atomically (format from the suffix, e.g. ``.png``, ``.pdf``, ``.svg``)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if not fmt:
        raise InputError(f"figure path {path} needs a suffix such as .png or .pdf")
    if fmt not in fig.canvas.get_supported_filetypes():
        raise InputError(
            f"cannot save figure as {path}: unknown format {fmt!r}; allowed: "
            f"{', '.join(sorted(fig.canvas.get_supported_filetypes()))}"
        )
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    if close:
        fig.clear()
    return path


def figure_to_rgb(fig) -> np.ndarray:
    """Render ``fig`` to a ``uint8 [H, W, 3]`` array (e.g. a frame for :func:`save_gif`)."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def save_gif(frames: Iterable[np.ndarray], path: str | Path, fps: float = 5.0) -> Path:
    """Write an animated GIF atomically from ``uint8`` frames (``[H, W, 3]`` or ``[H, W]``)."""
    import imageio.v3 as iio

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise InputError(f"GIF path must end in .gif, got {path}")
    check_positive("fps", fps)
    stack = [np.asarray(f) for f in frames]
    if not stack:
        raise InputError("save_gif needs at least one frame")
    for i, f in enumerate(stack):
        if f.dtype != np.uint8 or f.ndim not in (2, 3) or f.shape != stack[0].shape:
            raise InputError(
                f"frame {i} must be uint8 [H, W] or [H, W, 3] like frame 0 {stack[0].shape}, "
                f"got {f.dtype} {f.shape}"
            )
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.stack(stack), extension=".gif", duration=1000.0 / fps, loop=0)
    return path



def draw_reliability(ax, calib: dict[str, Any], *, label: str | None = None,
                     title: str | None = None) -> None:
    """A reliability diagram on ``ax`` from :func:`genexplore.uncertainty.scores.calibration`'s result.

    Observed occupied frequency against mean predicted probability per (non-empty) bin, the
    diagonal of perfect calibration, and the ECE in the legend; marker area grows with the
    bin's share of the cells, so the well-populated bins (most unknown cells sit near 0) stand
    out from the sparse ones.
    """
    counts = np.asarray(calib["counts"])
    keep = counts > 0
    x = np.asarray(calib["mean_predicted"])[keep]
    y = np.asarray(calib["observed_frequency"])[keep]
    share = counts[keep] / max(int(counts.sum()), 1)
    ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--")
    text = f"ECE {calib['ece']:.3f}"
    lines = ax.plot(x, y, lw=1.0, label=f"{label}: {text}" if label else text)
    ax.scatter(x, y, s=10 + 200 * np.sqrt(share), color=lines[0].get_color(), zorder=3)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("mean predicted occupancy")
    ax.set_ylabel("observed occupied frequency")
    ax.set_aspect("equal")
    if title:
        ax.set_title(title)
    ax.legend(fontsize=7, loc="upper left")


def reliability_figure(calibs: dict[str, dict[str, Any]], path: str | Path, *,
                       title: str | None = None) -> Path:
    """One reliability diagram with a curve per named calibration result, saved to ``path``."""
    if not calibs:
        raise InputError("reliability_figure needs at least one calibration result")
    fig, ax = new_figure(1, 1, size_in=(4.0, 4.0))
    for label, calib in calibs.items():
        draw_reliability(ax, calib, label=label, title=title)
    return save_figure(fig, path)
