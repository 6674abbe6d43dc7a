"""Task rewards ``c_j`` for the ACBBA allocator, selectable by name.

ACBBA scores a bundle as ``sum_j lambda**tau_j * c_j`` (paper, "Simulated Exploration
Experiments"), so only the relative values of ``c_j`` across tasks, and how they trade off
against the time discount, matter; multiplying every reward by one constant changes no
decision.  Each reward is normalised to ``[0, 1]`` so values are comparable between
settings and in logs:

* ``constant``: every task is worth 1.
* ``visible`` (visible entropy, the information-theoretic baseline): the number of unknown
  cells a scan from the task would see on the current map (rays cast with unknown and free
  cells transparent, occupied cells opaque; :func:`genexplore.lidar.count_visible_unknown`),
  divided by the number of cells the same scan sees from a cell centre on an unobstructed,
  all-unknown map (about ``pi * (range_m / resolution_m)**2`` plus the cells the disc's rim
  cuts): the fraction of the sensor footprint still unknown, 1 in the middle of unknown
  space.
* ``generative`` (generative entropy): the sum of the generative entropy (bits) in a
  ``box_m`` x ``box_m`` box centred on the task's cell (half-width
  ``round(box_m / 2 / resolution_m)`` cells), divided by the number of cells of the full box:
  the mean entropy per cell, with cells outside the map counted as 0 so boxes at the edge are
  not inflated.  Box sums come from one integral image (a summed-area table).

A reward is called as ``reward(observed, entropy, task_positions_m) -> [N] float64``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from genexplore.config import check_positive
from genexplore.errors import InputError
from genexplore.grid import OccupancyGrid


def _positions(task_positions_m) -> np.ndarray:
    pos = np.asarray(task_positions_m, dtype=np.float64)
    if pos.size == 0:
        return np.zeros((0, 2))
    if pos.ndim != 2 or pos.shape[1] != 2 or not np.all(np.isfinite(pos)):
        raise InputError(
            f"task_positions_m must be finite (x_m, y_m) points of shape [N, 2], got shape {pos.shape}"
        )
    return pos


def _check_observed(observed) -> OccupancyGrid:
    if not isinstance(observed, OccupancyGrid):
        raise InputError(f"observed must be an OccupancyGrid, got {type(observed).__name__}")
    return observed


@dataclass(frozen=True)
class ConstantReward:
    """Every task is worth the same (1)."""

    name = "constant"
    needs_entropy = False

    def __call__(self, observed: OccupancyGrid, entropy: np.ndarray | None, task_positions_m) -> np.ndarray:
        _check_observed(observed)
        return np.ones(len(_positions(task_positions_m)))


@functools.lru_cache(maxsize=16)
def _open_footprint_cells(range_cells: float, n_rays: int) -> float:
    """Cells a scan from a cell centre sees on an all-unknown map with nothing in the way."""
    from genexplore.lidar import count_visible_unknown

    n = 2 * int(math.ceil(range_cells)) + 3
    centre = np.array([n // 2 + 0.5])
    count = count_visible_unknown(np.zeros((n, n), np.uint8), centre, centre, range_cells, n_rays)
    return float(max(int(count[0]), 1))


@dataclass(frozen=True)
class VisibleEntropyReward:
    """Fraction of the sensor disc around the task that is unknown and in line of sight."""

    range_m: float = 10.0
    n_rays: int = 360

    name = "visible"
    needs_entropy = False

    def __post_init__(self) -> None:
        check_positive("range_m", self.range_m)
        if isinstance(self.n_rays, bool) or not isinstance(self.n_rays, (int, np.integer)) or self.n_rays < 1:
            raise InputError(f"n_rays must be an integer >= 1, got {self.n_rays!r}")

    def __call__(self, observed: OccupancyGrid, entropy: np.ndarray | None, task_positions_m) -> np.ndarray:
        from genexplore.lidar import count_visible_unknown

        grid = _check_observed(observed)
        pos = _positions(task_positions_m)
        if len(pos) == 0:
            return np.zeros(0)
        res = grid.resolution_m
        rows_f = (pos[:, 1] - grid.origin_m[1]) / res
        cols_f = (pos[:, 0] - grid.origin_m[0]) / res
        range_cells = self.range_m / res
        counts = count_visible_unknown(grid.cells, rows_f, cols_f, range_cells, int(self.n_rays))
        return np.asarray(counts, dtype=np.float64) / _open_footprint_cells(range_cells, int(self.n_rays))


@dataclass(frozen=True)
class GenerativeEntropyReward:
    """Mean generative entropy (bits per cell) in a ``box_m`` square centred on the task."""

    box_m: float = 10.0

    name = "generative"
    needs_entropy = True

    def __post_init__(self) -> None:
        check_positive("box_m", self.box_m)

    def __call__(self, observed: OccupancyGrid, entropy: np.ndarray | None, task_positions_m) -> np.ndarray:
        grid = _check_observed(observed)
        if entropy is None:
            raise InputError("the generative reward needs the generative entropy map, got entropy=None")
        ent = np.asarray(entropy, dtype=np.float64)
        if ent.shape != grid.shape:
            raise InputError(f"entropy shape {ent.shape} differs from the observed grid {grid.shape}")
        pos = _positions(task_positions_m)
        if len(pos) == 0:
            return np.zeros(0)
        res = grid.resolution_m
        half = max(0, int(round(self.box_m / 2.0 / res)))
        h, w = grid.shape
        sat = np.zeros((h + 1, w + 1))
        np.cumsum(np.cumsum(ent, axis=0), axis=1, out=sat[1:, 1:])
        row = np.floor((pos[:, 1] - grid.origin_m[1]) / res).astype(np.int64)
        col = np.floor((pos[:, 0] - grid.origin_m[0]) / res).astype(np.int64)
        r0 = np.clip(row - half, 0, h)
        r1 = np.clip(row + half + 1, 0, h)
        c0 = np.clip(col - half, 0, w)
        c1 = np.clip(col + half + 1, 0, w)
        total = sat[r1, c1] - sat[r0, c1] - sat[r1, c0] + sat[r0, c0]
        return np.maximum(total, 0.0) / float((2 * half + 1) ** 2)


REWARDS = {cls.name: cls for cls in (ConstantReward, VisibleEntropyReward, GenerativeEntropyReward)}


def make_reward(name: str, **kw):
    """The reward registered as ``name`` (one of :data:`REWARDS`) with options ``kw``."""
    if name not in REWARDS:
        raise InputError(f"unknown reward {name!r}; allowed: {', '.join(REWARDS)}")
    cls = REWARDS[name]
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(kw) - set(allowed))
    if unknown:
        raise InputError(
            f"unknown option(s) {', '.join(unknown)} for reward {name!r}; "
            f"allowed: {', '.join(allowed) if allowed else 'none'}"
        )
    return cls(**kw)
