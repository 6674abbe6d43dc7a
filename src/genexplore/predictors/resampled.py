"""Run a predictor trained on 0.5 m towns on a map of any resolution and size.

The shipped predictors learned what a street or a room looks like at 0.5 m per cell, on towns
of 100 m (200 cells).  A 0.1 m floor plan fed to them as it is would look five times larger
than anything they saw, and a map longer than the model's input limit is refused.  So
:class:`ResampledPredictor`:

1. brings the observation to the training resolution by area: a coarse cell is known when at
   least half of its fine cells are, occupied when any of its known fine cells is (a wall one
   fine cell thick must survive; the walls are what the prediction is for);
2. predicts on overlapping square tiles of the training town's size when the coarse map is
   larger than the model takes, blending the tiles where they overlap (weights fall towards a
   tile's edge, where it knows least of the surroundings); or, with ``large="downscale"``,
   brings the whole coarse map down further by area (an integer factor, walls kept as in 1.)
   until it fits the model's input and predicts it in one piece.  Tiling is the default: on
   held-out 200 m and 300 m towns it was the more accurate (docs/predictors.md, "Maps larger
   than the model's input"), since a downscaled town's streets and walls are thinner than
   anything the model saw in training;
   A coarse map smaller than a tile along a side (a 78 m building is 157 cells long at 0.5 m)
   is first padded to the tile's side with known free cells (``pad_small``, the default), so
   the model sees it at the scale it was trained at: its input encoding would otherwise
   stretch the map's longer side over the whole input, a quarter larger than a training
   town's streets or a training floor plan's rooms;
3. brings the probabilities back to the fine grid (each coarse value over its fine cells) and
   restores every observed cell exactly (occupied 1.0, free 0.0).

A map already at the training resolution and within the model's limit goes to the predictor
unchanged, so a town's trial is the same with or without the wrapper.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from genexplore.core.config import check_bool, check_choice, check_int, check_number
from genexplore.core.errors import InputError
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

#: The cell size of the towns the shipped predictors were trained on.
TRAINING_RESOLUTION_M = 0.5
#: The side of a training town in cells (100 m at 0.5 m): the tile side for large maps.
TRAINING_TILE_CELLS = 200
#: How a map larger than the model's input is predicted: overlapping tiles, or downscaled whole.
LARGE_MODES = ("tile", "downscale")


def downsample_cells(cells: np.ndarray, factor: int) -> np.ndarray:
    """Tri-state ``cells`` [H, W] to ``[ceil(H/f), ceil(W/f)]`` by area (see the module doc);
    cells beyond the map's edge in the last block count as unknown."""
    check_int("factor", factor, 1)
    if factor == 1:
        return cells
    h, w = cells.shape
    hp, wp = -(-h // factor) * factor, -(-w // factor) * factor
    padded = np.full((hp, wp), UNKNOWN, dtype=np.uint8)
    padded[:h, :w] = cells
    nr, nc = hp // factor, wp // factor
    # over each block's rows first (whole fine rows at a time), then over its columns: the same
    # exact counts as summing each block at once, in fewer and contiguous passes
    known_rows = (padded != UNKNOWN).view(np.uint8).reshape(nr, factor, wp).sum(axis=1, dtype=np.int64)
    known = known_rows.reshape(nr, nc, factor).sum(axis=2)
    occupied_rows = (padded == OCCUPIED).view(np.uint8).reshape(nr, factor, wp).max(axis=1)
    occupied = occupied_rows.reshape(nr, nc, factor).max(axis=2).astype(bool)
    out = np.full(known.shape, UNKNOWN, dtype=np.uint8)
    is_known = known * 2 >= factor * factor
    out[is_known] = FREE
    out[is_known & occupied] = OCCUPIED
    return out


def tile_starts(n: int, tile: int) -> list[int]:
    """Starts of tiles of side ``tile`` covering ``0..n`` with half-tile overlap; the last tile
    ends at the edge (every tile is full size, so all tiles go in one batch)."""
    if n <= tile:
        return [0]
    stride = max(tile // 2, 1)
    starts = list(range(0, n - tile, stride))
    return starts + [n - tile]


def _tent(n: int) -> np.ndarray:
    """Blending weights along a tile side: highest at the centre, small but positive at the
    ends, so overlapping tiles fade into each other instead of leaving a seam where one ends."""
    i = np.arange(n, dtype=np.float64)
    return np.minimum(i + 1.0, n - i) / ((n + 1) / 2.0) + 1e-3


def _pad_known_free(cells: np.ndarray, side: int) -> np.ndarray:
    """``cells`` in the first rows and columns of a grid at least ``side`` cells a side, the
    rest known free (how the model's input encoding pads a map, and how the data engine stores
    a floor plan smaller than its canvas)."""
    h, w = cells.shape
    out = np.full((max(h, side), max(w, side)), FREE, dtype=np.uint8)
    out[:h, :w] = cells
    return out


class ResampledPredictor:
    """``inner`` (a :class:`~genexplore.predictors.base.MapPredictor`) at its training
    resolution on a map of cells of ``resolution_m``, tiled (``large="tile"``) or downscaled
    (``large="downscale"``) when the map is larger than the model takes (see the module doc)."""

    def __init__(self, inner: Any, resolution_m: float, *,
                 training_resolution_m: float = TRAINING_RESOLUTION_M,
                 tile_cells: int = TRAINING_TILE_CELLS, large: str = "tile",
                 pad_small: bool = True) -> None:
        if not hasattr(inner, "predict_many"):
            raise InputError(f"ResampledPredictor needs a map predictor, got {type(inner).__name__}")
        self.inner = inner
        self.resolution_m = check_number("resolution_m", resolution_m, low=1e-3, high=100.0)
        check_number("training_resolution_m", training_resolution_m, low=1e-3, high=100.0)
        self.factor = max(int(round(training_resolution_m / self.resolution_m)), 1)
        self.tile_cells = check_int("tile_cells", tile_cells, 8, 100_000)
        check_choice("large", large, LARGE_MODES)
        self.large = large
        self.pad_small = check_bool("pad_small", pad_small)
        self.name = getattr(inner, "name", type(inner).__name__)
        self.stochastic = getattr(inner, "stochastic", False)

    def _limit(self) -> int:
        cfg = getattr(self.inner, "config", None)
        if cfg is None or not hasattr(cfg, "max_scale"):
            return 1 << 30
        return int(cfg.max_scale * self.inner.resolution)

    def passthrough(self, shape: tuple[int, int]) -> bool:
        """True when a map of ``shape`` goes to the predictor unchanged."""
        return self.factor == 1 and max(shape) <= self._limit()

    def predict(self, observed: OccupancyGrid | np.ndarray, *, n_samples: int = 1,
                generator: Any = None) -> np.ndarray:
        """``float32 [n_samples, H, W]`` occupancy probabilities, observed cells restored."""
        return self.predict_many([observed], n_samples=n_samples, generator=generator)[0]

    def predict_many(self, observed: list, *, n_samples: int = 1, generator: Any = None) -> np.ndarray:
        """Batched :meth:`predict`: ``float32 [B, n_samples, H, W]``; one inner call for all tiles."""
        cells = [np.asarray(o.cells if isinstance(o, OccupancyGrid) else o) for o in observed]
        if not cells:
            raise InputError("predict_many needs at least one observed map")
        shape = cells[0].shape
        if any(c.shape != shape for c in cells):
            raise InputError(f"all maps in one batch must have one shape, got {sorted({c.shape for c in cells})}")
        if self.passthrough(shape):
            return self.inner.predict_many(cells, n_samples=n_samples, generator=generator)
        coarse = [downsample_cells(c, self.factor) for c in cells]
        if self.large == "downscale":
            return self._predict_downscaled(cells, coarse, n_samples, generator)
        ch, cw = coarse[0].shape
        tile = min(self.tile_cells, self._limit())
        if self.pad_small and (ch < tile or cw < tile):
            coarse = [_pad_known_free(m, tile) for m in coarse]
        ph, pw = coarse[0].shape
        th, tw = min(tile, ph), min(tile, pw)
        windows = [(r, c) for r in tile_starts(ph, th) for c in tile_starts(pw, tw)]
        batch = [m[r:r + th, c:c + tw] for m in coarse for (r, c) in windows]
        probs = np.asarray(self.inner.predict_many(batch, n_samples=n_samples, generator=generator),
                           dtype=np.float32).reshape(len(coarse), len(windows), n_samples, th, tw)
        h, w = shape
        weight = np.outer(_tent(th), _tent(tw)).astype(np.float32)
        out = np.empty((len(cells), n_samples, h, w), dtype=np.float32)
        for b, fine in enumerate(cells):
            total = np.zeros((n_samples, ph, pw), dtype=np.float32)
            count = np.zeros((ph, pw), dtype=np.float32)
            for k, (r, c) in enumerate(windows):
                total[:, r:r + th, c:c + tw] += probs[b, k] * weight
                count[r:r + th, c:c + tw] += weight
            out[b] = self._back_to_fine((total / count)[:, :ch, :cw], fine, self.factor)
        return out

    def _predict_downscaled(self, cells: list, coarse: list, n_samples: int, generator: Any) -> np.ndarray:
        """The whole coarse map brought down by the smallest integer factor that fits the
        model's limit, predicted in one piece, brought back to the fine grid."""
        limit = self._limit()
        extra = max(1, -(-max(coarse[0].shape) // limit))
        small = [downsample_cells(c, extra) for c in coarse]
        probs = np.asarray(self.inner.predict_many(small, n_samples=n_samples, generator=generator),
                           dtype=np.float32)
        return np.stack([self._back_to_fine(p, fine, self.factor * extra) for p, fine in zip(probs, cells)])

    @staticmethod
    def _back_to_fine(probs: np.ndarray, fine: np.ndarray, factor: int) -> np.ndarray:
        """``probs [n_samples, h, w]`` of coarse cells of ``factor`` fine cells a side over the
        fine grid ``fine``, with its observed cells restored exactly."""
        h, w = fine.shape
        # clipped before it is repeated (the same values, a factor^2 fewer to clip)
        up = np.repeat(np.repeat(np.clip(probs, 0.0, 1.0), factor, axis=1), factor, axis=2)[:, :h, :w]
        up = np.ascontiguousarray(up)
        np.copyto(up, np.float32(1.0) if up.dtype == np.float32 else 1.0, where=(fine == OCCUPIED)[None])
        np.copyto(up, np.float32(0.0) if up.dtype == np.float32 else 0.0, where=(fine == FREE)[None])
        return up
