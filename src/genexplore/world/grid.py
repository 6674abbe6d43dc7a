"""The occupancy grid: one value type shared by every stage of the data flow.

Conventions (the single place they are written down; ``docs/conventions.md`` repeats them):

* ``cells`` is a 2-D ``uint8`` array indexed ``[row, col]``; values are :class:`CellState`.
* Row 0 is the **bottom** row of the map (smallest ``y``); rows grow with ``y`` (north),
  columns grow with ``x`` (east).  This is the ROS ``nav_msgs/OccupancyGrid`` layout.  ROS
  ``map_server`` image files store the *top* row first, so :mod:`genexplore.world.mapio` flips rows
  when it reads or writes an image.  Plot with ``imshow(..., origin="lower")``.
* ``origin_m = (x, y)`` is the world position of the outer (lower-left) corner of cell
  ``[0, 0]``; cell ``[r, c]`` covers ``x in [ox + c*res, ox + (c+1)*res)`` and
  ``y in [oy + r*res, oy + (r+1)*res)``, and its centre is at ``+ res/2``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from genexplore.core.errors import InputError


class CellState(IntEnum):
    """The three states of an occupancy cell (stored as ``uint8``)."""

    UNKNOWN = 0
    FREE = 1
    OCCUPIED = 2


UNKNOWN = np.uint8(CellState.UNKNOWN)
FREE = np.uint8(CellState.FREE)
OCCUPIED = np.uint8(CellState.OCCUPIED)

#: The most cells a grid may hold (25 M, e.g. 5000 x 5000: a 2.5 km square at 0.5 m, 125 times
#: the paper's 200 x 200 maps).  Every map reader and generator checks a declared size against
#: it *before* allocating, so a small file or config that declares a huge map (a PNG or .npy
#: header, a town of 1e6 m) is refused with one line instead of exhausting memory; grids of
#: this size already need a few hundred MB in the float64 fields the robots and metrics use.
MAX_CELLS = 25_000_000


def check_cell_count(what: str, shape: tuple[int, ...]) -> None:
    """Refuse ``shape`` (rows, cols, ...) with :class:`InputError` naming ``what`` when it holds
    more than :data:`MAX_CELLS` cells; call it on a declared shape before allocating."""
    n = 1
    for v in shape:
        n *= int(v)
    if n > MAX_CELLS:
        dims = " x ".join(str(int(v)) for v in shape)
        count = str(n) if n < 10**9 else f"{n:.4g}"  # exact near the limit, short when absurd
        raise InputError(
            f"{what} of {dims} = {count} cells is more than the limit of {MAX_CELLS} cells "
            f"(genexplore.world.grid.MAX_CELLS)"
        )


def _check_cells(cells: np.ndarray, name: str = "cells") -> np.ndarray:
    if not isinstance(cells, np.ndarray):
        raise InputError(f"{name} must be a numpy array, got {type(cells).__name__}")
    if cells.ndim != 2:
        raise InputError(f"{name} must be 2-D [rows, cols], got shape {cells.shape}")
    if cells.shape[0] < 1 or cells.shape[1] < 1:
        raise InputError(f"{name} must not be empty, got shape {cells.shape}")
    check_cell_count(name, cells.shape)
    if cells.dtype != np.uint8:
        raise InputError(
            f"{name} must have dtype uint8 with values in {{0 unknown, 1 free, 2 occupied}}, "
            f"got dtype {cells.dtype}"
        )
    if cells.max() > OCCUPIED:
        raise InputError(
            f"{name} holds value {int(cells.max())}; allowed are 0 unknown, 1 free, 2 occupied"
        )
    return cells


def world_to_cell(x_m, y_m, origin_m: tuple[float, float], resolution_m: float):
    """World coordinates (m) to integer ``(row, col)`` arrays: ``floor((x - ox) / res)`` for the
    column, the same along y for the row (cell ``[r, c]`` spans ``[ox + c res, ox + (c+1) res)``).
    Points outside the grid give indices outside it.  The numba kernels of the lidar and the
    planner inline the same rule on scalars."""
    col = np.floor((np.asarray(x_m, dtype=float) - origin_m[0]) / resolution_m)
    row = np.floor((np.asarray(y_m, dtype=float) - origin_m[1]) / resolution_m)
    return row.astype(np.int64), col.astype(np.int64)


def cell_to_world(row, col, origin_m: tuple[float, float], resolution_m: float):
    """Integer ``(row, col)`` to the world coordinates ``(x_m, y_m)`` of the cell centre."""
    x = origin_m[0] + (np.asarray(col, dtype=float) + 0.5) * resolution_m
    y = origin_m[1] + (np.asarray(row, dtype=float) + 0.5) * resolution_m
    return x, y


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A tri-state occupancy grid with its metric frame.

    ``cells`` is kept as given (no copy); treat it as read-only and use :meth:`with_cells`
    to derive a new grid.
    """

    cells: np.ndarray
    resolution_m: float = 0.5
    origin_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        _check_cells(self.cells)
        res = float(self.resolution_m)
        if not np.isfinite(res) or res <= 0:
            raise InputError(f"resolution_m must be a positive number, got {self.resolution_m!r}")
        object.__setattr__(self, "resolution_m", res)
        try:
            ox, oy = (float(v) for v in self.origin_m)
        except (TypeError, ValueError):
            raise InputError(f"origin_m must be (x, y) in metres, got {self.origin_m!r}") from None
        if not (np.isfinite(ox) and np.isfinite(oy)):
            raise InputError(f"origin_m must be finite, got {self.origin_m!r}")
        object.__setattr__(self, "origin_m", (ox, oy))

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def full(
        cls,
        shape: tuple[int, int],
        state: CellState = CellState.UNKNOWN,
        *,
        resolution_m: float = 0.5,
        origin_m: tuple[float, float] = (0.0, 0.0),
    ) -> "OccupancyGrid":
        return cls(np.full(shape, int(state), dtype=np.uint8), resolution_m, origin_m)

    def with_cells(self, cells: np.ndarray) -> "OccupancyGrid":
        """A grid in the same frame with other cells (must have the same shape)."""
        if cells.shape != self.cells.shape:
            raise InputError(f"cells shape {cells.shape} differs from grid shape {self.shape}")
        return OccupancyGrid(cells, self.resolution_m, self.origin_m)

    def copy(self) -> "OccupancyGrid":
        return self.with_cells(self.cells.copy())

    # -- shape and frame ------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.cells.shape  # type: ignore[return-value]

    @property
    def height_cells(self) -> int:
        return int(self.cells.shape[0])

    @property
    def width_cells(self) -> int:
        return int(self.cells.shape[1])

    @property
    def size_m(self) -> tuple[float, float]:
        """(width_m, height_m): extent along x and y."""
        return (self.width_cells * self.resolution_m, self.height_cells * self.resolution_m)

    def world_to_cell(self, x_m, y_m):
        """World coordinates to integer (row, col); points outside give indices outside."""
        return world_to_cell(x_m, y_m, self.origin_m, self.resolution_m)

    def cell_to_world(self, row, col):
        """Integer (row, col) to the world coordinates (x_m, y_m) of the cell centre."""
        return cell_to_world(row, col, self.origin_m, self.resolution_m)

    def in_bounds(self, row, col):
        row = np.asarray(row)
        col = np.asarray(col)
        return (row >= 0) & (row < self.height_cells) & (col >= 0) & (col < self.width_cells)

    # -- contents -------------------------------------------------------------------------
    @property
    def known_mask(self) -> np.ndarray:
        return self.cells != UNKNOWN

    @property
    def unknown_mask(self) -> np.ndarray:
        return self.cells == UNKNOWN

    @property
    def occupied_mask(self) -> np.ndarray:
        return self.cells == OCCUPIED

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OccupancyGrid):
            return NotImplemented
        return (
            self.resolution_m == other.resolution_m
            and self.origin_m == other.origin_m
            and np.array_equal(self.cells, other.cells)
        )

    def __repr__(self) -> str:
        counts = np.bincount(self.cells.ravel(), minlength=3)
        return (
            f"OccupancyGrid(shape={self.shape}, resolution_m={self.resolution_m}, "
            f"origin_m={self.origin_m}, unknown={counts[0]}, free={counts[1]}, "
            f"occupied={counts[2]})"
        )


def dilate_cross(mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by its 4 neighbours (``ndimage.binary_dilation`` with the 4-neighbour
    cross, nothing beyond the edge), from four shifted ORs: the same cells, at a small part of
    the cost (the frontier mask of the task pool, the data engine's enterable cells)."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def observable_mask(truth: OccupancyGrid | np.ndarray) -> np.ndarray:
    """Cells a lidar can ever observe: free cells and occupied cells 8-adjacent to a free cell.

    Coverage and map accuracy are counted over these cells, a definition the paper leaves
    open: building interiors can never be seen, so counting them would cap coverage well below
    the paper's 99.6 % "cells uncovered" threshold.
    """
    from scipy.ndimage import binary_dilation

    cells = truth.cells if isinstance(truth, OccupancyGrid) else _check_cells(truth, "truth")
    free = cells == FREE
    near_free = binary_dilation(free, structure=np.ones((3, 3), dtype=bool))
    return free | (near_free & (cells == OCCUPIED))


def coverage(observed: OccupancyGrid | np.ndarray, observable: np.ndarray) -> float:
    """Fraction of the observable cells that are known in ``observed``."""
    cells = observed.cells if isinstance(observed, OccupancyGrid) else observed
    n = int(observable.sum())
    if n == 0:
        return 1.0
    return float(((cells != UNKNOWN) & observable).sum() / n)
