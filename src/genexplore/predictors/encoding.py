"""Encode occupancy grids as images for the map predictors, and decode predictions back.

The paper feeds its inpainting models "the tri-state map as a grayscale image (black occupied,
white free, gray unknown) plus a binary mask" at the model's resolution.  This module is the
one place that conversion happens, in both directions:

* :func:`encode` turns an observed grid ``[H, W]`` into an :class:`EncodedMap` of size
  ``[S, S]``: ``image`` (occupied 0.0, free 1.0, unknown 0.5) and ``mask`` (1.0 = unknown,
  to inpaint; 0.0 = known).
* :func:`decode` turns the model's occupancy probability at ``[S, S]`` (or a batch
  ``[K, S, S]``) back into ``[H, W]`` and restores every observed cell exactly
  (occupied 1.0, free 0.0), so a prediction never contradicts what the robots saw.
* :func:`truth_to_image` makes the training target: the probability of "occupied" at
  ``[S, S]``.  Note the polarity: the *input* image is brightness (occupied = 0.0), the
  *target* and the model output are occupancy probability (occupied = 1.0).

Resampling rules (learnt from a throwaway network trained early in the project, the reasons
given with each rule):

* **Padding.**  A grid that is not square is padded to a square of side ``L = max(H, W)``:
  the grid sits in the lower-left corner (rows ``0..H-1``, columns ``0..W-1``, row 0 is the
  bottom row as everywhere) and the padding fills the rows above and the columns to the
  right.  Padding cells are encoded as *known free* (white, mask 0): the towns' surroundings
  are open ground, and a known value keeps the model from spending effort inpainting outside
  the map.  :func:`decode` crops the padding off again.
* **Downsampling is true area averaging**, also for non-integer factors (200 -> 128): each
  model pixel covers a square footprint of ``L / S`` cells and averages the cells it overlaps,
  weighted by the overlap area (a separable overlap-weight matrix ``A``; ``A @ img @ A.T``).
  Nearest-neighbour sampling would drop about a third of the one-cell observed walls; with
  area averaging a one-cell wall always darkens some pixel.
* **Gray values average the known cells only.**  A model pixel's ``image`` value is the
  overlap-weighted mean brightness of the *known* cells in its footprint; a pixel whose
  footprint holds no known cell is 0.5.  This keeps thin observed walls visible even where
  they border unknown space.
* **Mask rule.**  ``mask`` is 1.0 when the unknown cells cover at least half of the pixel's
  footprint (overlap-weighted), else 0.0.
* **Upsampling back** (``S < L``) is bilinear interpolation (order 1, pixel centres aligned,
  edge values extended).  When the model resolution exceeds the grid (``S > L``, e.g. a
  64 x 64 map at 128) the encoder's area averaging upsamples and the decoder area-averages
  back down; when ``S == L`` both directions are the identity.

Maps larger than the model resolution are simply downsampled more; nothing is cropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from genexplore.core.config import check_int
from genexplore.core.errors import InputError
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, _check_cells

#: Brightness of each cell state in the model's input image.
OCCUPIED_VALUE = 0.0
FREE_VALUE = 1.0
UNKNOWN_VALUE = 0.5
#: A model pixel is masked (to inpaint) when at least this fraction of its footprint is unknown.
MASK_UNKNOWN_FRACTION = 0.5


@dataclass(frozen=True, eq=False)
class EncodedMap:
    """An observed grid at model resolution, with what :func:`decode` needs to undo it.

    ``image`` and ``mask`` are ``float32 [S, S]`` (see the module docstring for their values).
    ``source_shape`` is the grid's ``(H, W)``; ``padded_side`` is ``L = max(H, W)``, the side
    of the square the grid was padded to (padding above and to the right).  ``cells`` is the
    observed ``uint8`` grid itself (not copied), so :func:`decode` can restore known cells.
    """

    image: np.ndarray
    mask: np.ndarray
    source_shape: tuple[int, int]
    padded_side: int
    cells: np.ndarray

    @property
    def size(self) -> int:
        """The model resolution ``S``."""
        return int(self.image.shape[0])


def _check_size(size: object) -> int:
    return check_int("size", size, 1, 8192)


def _cells_of(observed: OccupancyGrid | np.ndarray, name: str = "observed") -> np.ndarray:
    if isinstance(observed, OccupancyGrid):
        return observed.cells
    return _check_cells(observed, name)


@lru_cache(maxsize=64)
def area_matrix(n_in: int, n_out: int) -> np.ndarray:
    """``float64 [n_out, n_in]`` overlap weights for exact area resampling along one axis.

    Output pixel ``i`` covers input interval ``[i * n_in / n_out, (i + 1) * n_in / n_out)``;
    entry ``[i, j]`` is the length of its overlap with input cell ``[j, j + 1)`` divided by
    the footprint length, so every row sums to 1.  Works for both directions (for
    ``n_out > n_in`` each output pixel lies in one or two cells).  The result is read-only.
    """
    edges_out = np.arange(n_out + 1, dtype=np.float64) * (n_in / n_out)
    lo = np.maximum(edges_out[:-1, None], np.arange(n_in)[None, :])
    hi = np.minimum(edges_out[1:, None], np.arange(1, n_in + 1)[None, :])
    weights = np.clip(hi - lo, 0.0, None) / (n_in / n_out)
    weights.setflags(write=False)
    return weights


def _area_resize(img: np.ndarray, n_out: int) -> np.ndarray:
    """Area-average a square ``[L, L]`` or batched ``[K, L, L]`` array to side ``n_out``."""
    a = area_matrix(img.shape[-1], n_out)
    return a @ img @ a.T


def _pad_square(arr: np.ndarray, side: int, fill: float) -> np.ndarray:
    h, w = arr.shape
    if h == w == side:
        return arr
    out = np.full((side, side), fill, dtype=arr.dtype)
    out[:h, :w] = arr
    return out


def encode(observed: OccupancyGrid | np.ndarray, size: int) -> EncodedMap:
    """Encode an observed tri-state grid as the model's ``image`` and ``mask`` at ``size``.

    ``observed`` is an :class:`~genexplore.world.grid.OccupancyGrid` or a ``uint8`` cell array.
    """
    cells = _cells_of(observed)
    size = _check_size(size)
    h, w = cells.shape
    side = max(h, w)
    known = _pad_square((cells != UNKNOWN).astype(np.float64), side, 1.0)
    bright = _pad_square((cells == FREE).astype(np.float64), side, 1.0)  # known cells: 1 free
    if side == size:
        known_frac, bright_sum = known, bright
    else:
        known_frac = _area_resize(known, size)
        bright_sum = _area_resize(bright, size)  # = weighted sum over known free cells
    with np.errstate(invalid="ignore", divide="ignore"):
        image = np.where(known_frac > 1e-9, bright_sum / known_frac, UNKNOWN_VALUE)
    image = np.clip(image, 0.0, 1.0)
    mask = (1.0 - known_frac) >= MASK_UNKNOWN_FRACTION - 1e-9
    return EncodedMap(
        image=image.astype(np.float32),
        mask=mask.astype(np.float32),
        source_shape=(h, w),
        padded_side=side,
        cells=cells,
    )


@lru_cache(maxsize=64)
def bilinear_matrix(n_in: int, n_out: int) -> np.ndarray:
    """``float32 [n_out, n_in]`` weights of bilinear (order 1) resampling along one axis.

    Pixel centres are aligned (output centre ``i`` sits at input coordinate
    ``(i + 0.5) * n_in / n_out - 0.5``) and edge values are extended: the same result as
    ``skimage.transform.resize(..., order=1, mode="edge", anti_aliasing=False)``, but as a
    separable matrix product, which decodes a batch of samples many times faster.
    """
    x = np.clip((np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5, 0.0, n_in - 1)
    i0 = np.floor(x).astype(np.int64)
    i1 = np.minimum(i0 + 1, n_in - 1)
    frac = x - i0
    weights = np.zeros((n_out, n_in), dtype=np.float64)
    np.add.at(weights, (np.arange(n_out), i0), 1.0 - frac)
    np.add.at(weights, (np.arange(n_out), i1), frac)
    weights = weights.astype(np.float32)
    weights.setflags(write=False)
    return weights


def decode(
    prob: np.ndarray,
    encoded_or_observed: EncodedMap | OccupancyGrid | np.ndarray,
    observed: OccupancyGrid | np.ndarray | None = None,
) -> np.ndarray:
    """Map model output back to the grid and restore the observed cells exactly.

    ``prob`` is the predicted probability of "occupied" at model resolution, ``[S, S]`` or a
    batch ``[K, S, S]``, with values in ``[0, 1]`` (values slightly outside are clipped; NaN is
    refused).  ``encoded_or_observed`` is the :class:`EncodedMap` the prediction was made from,
    or the observed grid itself (its shape fixes the geometry).  ``observed`` optionally gives
    the observed cells to restore (default: those inside the :class:`EncodedMap`, or the grid
    passed as the second argument).  Returns ``float32 [H, W]`` (or ``[K, H, W]``) in
    ``[0, 1]`` with observed occupied cells exactly 1.0 and observed free cells exactly 0.0.
    """
    if isinstance(encoded_or_observed, EncodedMap):
        enc_cells = encoded_or_observed.cells
        h, w = encoded_or_observed.source_shape
    else:
        enc_cells = _cells_of(encoded_or_observed, "encoded_or_observed")
        h, w = enc_cells.shape
    cells = enc_cells if observed is None else _cells_of(observed)
    if cells.shape != (h, w):
        raise InputError(f"observed grid has shape {cells.shape}, but the encoding is of {(h, w)}")
    if not isinstance(prob, np.ndarray):
        raise InputError(f"prob must be a numpy array, got {type(prob).__name__}")
    if prob.ndim not in (2, 3) or prob.shape[-1] != prob.shape[-2] or prob.shape[-1] < 1:
        raise InputError(f"prob must be [S, S] or [K, S, S] with square images, got {prob.shape}")
    if not np.issubdtype(prob.dtype, np.floating):
        raise InputError(f"prob must be a floating-point array, got dtype {prob.dtype}")
    if isinstance(encoded_or_observed, EncodedMap) and prob.shape[-1] != encoded_or_observed.size:
        raise InputError(
            f"prob has resolution {prob.shape[-1]}, but the map was encoded at "
            f"{encoded_or_observed.size}"
        )
    if not np.all(np.isfinite(prob)):
        raise InputError("prob contains NaN or infinite values")
    batched = prob.ndim == 3
    p = np.asarray(prob, dtype=np.float32)
    if not batched:
        p = p[None]
    side = max(h, w)
    size = p.shape[-1]
    if size < side:
        u = bilinear_matrix(size, side)
        full = u @ p @ u.T
    elif size > side:
        a = area_matrix(size, side).astype(np.float32)
        full = a @ p @ a.T
    else:
        full = p
    out = np.clip(full[:, :h, :w], 0.0, 1.0).astype(np.float32)
    out[:, cells == OCCUPIED] = 1.0
    out[:, cells == FREE] = 0.0
    return out if batched else out[0]


def truth_to_image(cells: OccupancyGrid | np.ndarray, size: int) -> np.ndarray:
    """The training target: probability of "occupied" at model resolution, ``float32 [S, S]``.

    ``cells`` is a ground-truth grid holding only free and occupied cells.  It is padded like
    :func:`encode` (padding counts as free) and area-averaged, so a model pixel's value is the
    fraction of its footprint that is occupied.
    """
    arr = _cells_of(cells, "cells")
    size = _check_size(size)
    if np.any(arr == UNKNOWN):
        raise InputError("truth cells must be free or occupied only; found unknown cells")
    side = max(arr.shape)
    occ = _pad_square((arr == OCCUPIED).astype(np.float64), side, 0.0)
    out = occ if side == size else _area_resize(occ, size)
    return np.clip(out, 0.0, 1.0).astype(np.float32)
