"""A 2-D lidar on an occupancy grid: ray casting with occlusion, fused into observed maps.

The sensor casts ``n_rays`` rays at evenly spaced angles ``2*pi*k/n_rays`` from the robot's
sub-cell position.  Each ray walks the grid cell by cell with the Amanatides-Woo traversal
(the cells it passes through, in order) until it has travelled ``range_m``, leaves the map
or enters a cell that is occupied in the ground truth.  Cells passed through are marked free;
the occupied cell that stops the ray is marked occupied; cells behind it stay unknown.

Decisions the paper leaves open (tested in ``tests/test_lidar.py``):

* **Range.** A cell is seen when the ray *enters* it within ``range_m`` of the sensor
  (its entry distance along the ray is at most the range).
* **Diagonal gaps.** The traversal is 4-connected: when a ray passes exactly through a cell
  corner it visits one of the two side cells before the diagonal one.  A ray therefore never
  slips between two diagonally touching occupied cells, so a wall drawn 8-connected (a
  rasterised diagonal line) is opaque, as a real wall would be.
* **Truth values.** Cells of the truth that are not ``OCCUPIED`` are treated as free space.
* **Fusion.** Fusion is perfect (as in the paper): a scan writes the true state of each seen
  cell into the team map and into each robot's own map; the truth is consistent, so writes
  never disagree.

Coordinates: ``x_m, y_m`` are world metres; the kernels work in fractional cell units,
``col_f = (x_m - ox) / res`` and ``row_f = (y_m - oy) / res``, so cell ``[r, c]`` spans
``row_f in [r, r+1)`` and ``col_f in [c, c+1)`` (see ``docs/conventions.md``).

The numba kernels (``@njit(cache=True)``) are also called directly by the data-generation
rollout loop (:mod:`genexplore.datagen.robots`), which runs entirely in compiled code; it uses
:func:`scan_pending_kernel`, which gives the same maps as :func:`scan_kernel` but casts only
the rays that can still see an unknown cell (the mission's scans use :func:`scan_kernel`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from genexplore.core.config import check_int, check_number, check_positive
from genexplore.core.errors import InputError

_UNKNOWN = 0
_FREE = 1
_OCCUPIED = 2


@dataclass(frozen=True)
class LidarConfig:
    """Sensor parameters: maximum range (paper: 10 m) and the number of rays per scan."""

    range_m: float = 10.0
    n_rays: int = 360

    def __post_init__(self) -> None:
        check_number("range_m", self.range_m, low=0.0, high=1e4)
        check_positive("range_m", self.range_m)
        check_int("n_rays", self.n_rays, 1, 100_000)


def inverse_directions(cos_a: np.ndarray, sin_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1 / cos and 1 / sin of the ray directions (inf where a component is 0), for
    :func:`scan_pending_kernel`."""
    with np.errstate(divide="ignore"):
        return 1.0 / cos_a, 1.0 / sin_a


def ray_directions(n_rays: int) -> tuple[np.ndarray, np.ndarray]:
    """(cos, sin) of the ray angles ``2*pi*k/n_rays``, k = 0..n_rays-1 (counter-clockwise from +x)."""
    angles = np.arange(n_rays, dtype=np.float64) * (2.0 * np.pi / n_rays)
    return np.cos(angles), np.sin(angles)


# --------------------------------------------------------------------------------------------
# numba kernels (fractional cell coordinates)
# --------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _axis_setup(p: float, d: float):
    """Step direction, distance to the first boundary and distance between boundaries on one axis."""
    if d > 0.0:
        return 1, (math.floor(p) + 1.0 - p) / d, 1.0 / d
    if d < 0.0:
        return -1, (p - math.floor(p)) / (-d), -1.0 / d
    return 0, math.inf, math.inf


@njit(cache=True, inline="always")
def _advance(r, c, step_r, step_c, t_max_r, t_max_c, t_delta_r, t_delta_c, range_cells):
    """One Amanatides-Woo step to the next cell; ``ok`` is False once the ray leaves its range.

    Strict '<': at an exact corner the row step comes first, then the column step, so the walk
    stays 4-connected and cannot pass between diagonal neighbours.
    """
    if t_max_c < t_max_r:
        if t_max_c > range_cells:
            return False, r, c, t_max_r, t_max_c
        return True, r, c + step_c, t_max_r, t_max_c + t_delta_c
    if t_max_r > range_cells:
        return False, r, c, t_max_r, t_max_c
    return True, r + step_r, c, t_max_r + t_delta_r, t_max_c


@njit(cache=True, inline="always")
def _cast_ray(truth, row_f, col_f, r0, c0, cos_k, sin_k, range_cells, observed, within,
              use_within, block_left, block_shift):  # fmt: skip
    """Walk one ray from (row_f, col_f) in cell (r0, c0) up to ``range_cells``, writing what
    it sees into ``observed`` until the first occupied cell; returns the cells newly known
    (only where ``within`` when ``use_within``), each also counted off ``block_left`` when
    ``block_shift >= 0`` (see :func:`scan_kernel`)."""
    n_rows, n_cols = truth.shape
    step_c, t_max_c, t_delta_c = _axis_setup(col_f, cos_k)
    step_r, t_max_r, t_delta_r = _axis_setup(row_f, sin_k)
    r = r0
    c = c0
    newly = 0
    while True:
        ok, r, c, t_max_r, t_max_c = _advance(r, c, step_r, step_c, t_max_r, t_max_c,
                                              t_delta_r, t_delta_c, range_cells)
        if not ok:
            break
        if r < 0 or r >= n_rows or c < 0 or c >= n_cols:
            break
        hit = truth[r, c] == _OCCUPIED
        if observed[r, c] == _UNKNOWN:
            if not use_within or within[r, c]:
                newly += 1
                if block_shift >= 0:
                    block_left[r >> block_shift, c >> block_shift] -= 1
            observed[r, c] = _OCCUPIED if hit else _FREE
        if hit:
            break
    return newly


@njit(cache=True)
def scan_kernel(
    truth, row_f, col_f, range_cells, cos_a, sin_a, observed, within, use_within, block_left, block_shift
):  # fmt: skip
    """Cast all rays on ``truth`` from (row_f, col_f); write seen cells into ``observed``.

    Returns the number of cells of ``observed`` that were unknown before and are known now,
    counting only cells where ``within`` is true when ``use_within`` is set.  A start outside
    the map sees nothing.  With ``block_shift >= 0``, each counted cell also decrements
    ``block_left[r >> block_shift, c >> block_shift]`` (per-block counts of cells still to be
    seen, which let the rollout loop skip scans that cannot see anything new).
    """
    n_rows, n_cols = truth.shape
    r0 = int(math.floor(row_f))
    c0 = int(math.floor(col_f))
    if r0 < 0 or r0 >= n_rows or c0 < 0 or c0 >= n_cols:
        return 0
    newly = 0
    start_state = _OCCUPIED if truth[r0, c0] == _OCCUPIED else _FREE
    if observed[r0, c0] == _UNKNOWN and (not use_within or within[r0, c0]):
        newly += 1
        if block_shift >= 0:
            block_left[r0 >> block_shift, c0 >> block_shift] -= 1
    observed[r0, c0] = start_state
    if start_state == _OCCUPIED:
        return newly
    for k in range(cos_a.shape[0]):
        newly += _cast_ray(truth, row_f, col_f, r0, c0, cos_a[k], sin_a[k], range_cells,
                           observed, within, use_within, block_left, block_shift)
    return newly


# Half the diagonal of one cell, rounded up: every point of a cell lies within this distance
# of its centre (used to bound the rays that can pass through a cell).
_HALF_DIAG = 0.70711
_ANGLE_MARGIN_RAD = 1e-7
_SLACK = 1e-6
"""Cells by which the ray-square tests are made generous (rounding is about 1e-13 here)."""


@njit(cache=True, inline="always")
def _slab(p, d, inv_d, lo, hi, t_in, t_out):
    """Clip the ray parameter interval [t_in, t_out] to the slab lo <= p + t d <= hi
    (``inv_d`` = 1 / d: a product is cheaper than a division, and the slack covers its ulp)."""
    if d == 0.0:
        if p < lo or p > hi:
            return 1.0, 0.0  # parallel and outside: empty
        return t_in, t_out
    t1 = (lo - p) * inv_d
    t2 = (hi - p) * inv_d
    if t1 > t2:
        t1, t2 = t2, t1
    return max(t_in, t1), min(t_out, t2)


@njit(cache=True, inline="always")
def _mark_rays(ray_reach, row_f, col_f, r_lo, c_lo, size, range_cells, d_angle, cos_a, sin_a,
               inv_cos, inv_sin):
    """Mark the rays from (row_f, col_f) that can enter a cell of the square of ``size`` cells
    at (r_lo, c_lo) within the range: raise their ``ray_reach`` to where they leave it.

    The candidates are the rays within the angle the square's circumscribed disc subtends;
    each is then intersected with the square (slab test), grown by :data:`_SLACK` cells so
    that rounding (in here and in the traversal's running sums) never drops a ray that the
    traversal would take into it.  A ray whose entry lies beyond the range is not marked.
    """
    half = 0.5 * size
    dr = r_lo + half - row_f
    dc = c_lo + half - col_f
    near_r = max(abs(dr) - half, 0.0)
    near_c = max(abs(dc) - half, 0.0)
    if math.hypot(near_r, near_c) > range_cells + _SLACK:
        return
    n_rays = ray_reach.shape[0]
    radius = size * _HALF_DIAG
    rho = math.hypot(dr, dc)
    if rho <= radius * (1.0 + 1e-9) + 1e-9:  # the sensor lies in the disc: try every ray
        k_lo, k_hi = 0, n_rays - 1
    else:
        theta = math.atan2(dr, dc)  # ray k points along (sin, cos) = angle 2 pi k / n
        spread = math.asin(radius / rho) + _ANGLE_MARGIN_RAD
        k_lo = int(math.floor((theta - spread) / d_angle))
        k_hi = int(math.ceil((theta + spread) / d_angle))
        if k_hi - k_lo >= n_rays:
            k_lo, k_hi = 0, n_rays - 1
    lo_r = r_lo - _SLACK
    hi_r = r_lo + size + _SLACK
    lo_c = c_lo - _SLACK
    hi_c = c_lo + size + _SLACK
    limit = range_cells + _SLACK
    for k in range(k_lo, k_hi + 1):
        kk = k % n_rays
        t_in, t_out = _slab(row_f, sin_a[kk], inv_sin[kk], lo_r, hi_r, 0.0, math.inf)
        t_in, t_out = _slab(col_f, cos_a[kk], inv_cos[kk], lo_c, hi_c, t_in, t_out)
        if t_in > t_out or t_in > limit:
            continue
        far = t_out + _SLACK
        if ray_reach[kk] < far:
            ray_reach[kk] = far


@njit(cache=True)
def scan_pending_kernel(
    truth, row_f, col_f, range_cells, cos_a, sin_a, inv_cos, inv_sin, observed, within,
    block_left, block_shift, ray_reach, cell_limit, group_limit, block_limit,
):  # fmt: skip
    """:func:`scan_kernel` with ``use_within`` and blocks, casting only the rays that can see news.

    The result (``observed``, ``block_left`` and the returned count) is exactly that of
    ``scan_kernel(..., within, True, block_left, block_shift)``, on the conditions the data
    engine meets: ``observed`` holds only true states of ``truth`` (so rewriting a known cell
    changes nothing) and ``within`` holds every cell a ray can enter (non-occupied cells and
    occupied cells 4-adjacent to one: a ray moves between 4-adjacent cells and stops in the
    first occupied one).  Then a ray changes the map only where it enters a cell still unknown
    and within, which ``block_left`` counts per block.  The cells still unknown in the blocks
    in reach are taken one by one, or in 2 x 2 or 4 x 4 groups or whole blocks when a block
    has more than ``cell_limit``, ``group_limit`` or ``block_limit`` of them (marking many
    single cells costs more than the extra rays); each square marks the rays that enter it
    within the range (:func:`_mark_rays`) with the distance at which they leave it.  A ray is
    cast only up to the farthest such distance on it (``ray_reach``, scratch of ``n_rays``
    floats) and not at all when none lies on it; beyond that it could only rewrite known
    cells.  In a rollout about one cast ray in ten of :func:`scan_kernel` is left.
    ``inv_cos``/``inv_sin``: :func:`inverse_directions` of ``cos_a``/``sin_a``.
    """
    n_rows, n_cols = truth.shape
    r0 = int(math.floor(row_f))
    c0 = int(math.floor(col_f))
    if r0 < 0 or r0 >= n_rows or c0 < 0 or c0 >= n_cols:
        return 0
    newly = 0
    start_state = _OCCUPIED if truth[r0, c0] == _OCCUPIED else _FREE
    if observed[r0, c0] == _UNKNOWN and within[r0, c0]:
        newly += 1
        block_left[r0 >> block_shift, c0 >> block_shift] -= 1
    observed[r0, c0] = start_state
    if start_state == _OCCUPIED:
        return newly
    n_rays = cos_a.shape[0]
    d_angle = 2.0 * math.pi / n_rays
    for k in range(n_rays):
        ray_reach[k] = -1.0
    size = 1 << block_shift
    reach = range_cells + _HALF_DIAG
    n_br, n_bc = block_left.shape
    b_r0 = max(int(row_f - reach), 0) >> block_shift
    b_r1 = min(min(int(row_f + reach), n_rows - 1) >> block_shift, n_br - 1)
    b_c0 = max(int(col_f - reach), 0) >> block_shift
    b_c1 = min(min(int(col_f + reach), n_cols - 1) >> block_shift, n_bc - 1)
    any_ray = False
    for br in range(b_r0, b_r1 + 1):
        for bc in range(b_c0, b_c1 + 1):
            left = block_left[br, bc]
            if left <= 0:
                continue
            any_ray = True
            # groups of g x g cells: single cells when few are left, coarser when many
            g = 1 if left <= cell_limit else (2 if left <= group_limit else 4)
            if left > block_limit:
                g = size
            if g > size:
                g = size
            for gr in range(br << block_shift, min((br + 1) << block_shift, n_rows), g):
                for gc in range(bc << block_shift, min((bc + 1) << block_shift, n_cols), g):
                    found = False
                    for r in range(gr, min(gr + g, n_rows)):
                        for c in range(gc, min(gc + g, n_cols)):
                            if observed[r, c] == _UNKNOWN and within[r, c]:
                                found = True
                    if found:
                        _mark_rays(ray_reach, row_f, col_f, gr, gc, g, range_cells, d_angle,
                                   cos_a, sin_a, inv_cos, inv_sin)
    if not any_ray:
        return newly
    for k in range(n_rays):
        ray_range = ray_reach[k]
        if ray_range < 0.0:
            continue
        if ray_range > range_cells:
            ray_range = range_cells
        newly += _cast_ray(truth, row_f, col_f, r0, c0, cos_a[k], sin_a[k], ray_range,
                           observed, within, True, block_left, block_shift)
    return newly


@njit(cache=True)
def _visible_cells(cells, row_f, col_f, range_cells, cos_a, sin_a, stamp, stamp_id, out_r, out_c):
    """Cells a scan from (row_f, col_f) reaches on ``cells`` (occupied opaque, others transparent).

    Each reached cell is listed once (``stamp`` marks cells already listed for ``stamp_id``);
    writes their indices into ``out_r``/``out_c`` and returns how many.  ``out_*`` must hold at
    least the number of cells of the map.
    """
    n_rows, n_cols = cells.shape
    r0 = int(math.floor(row_f))
    c0 = int(math.floor(col_f))
    if r0 < 0 or r0 >= n_rows or c0 < 0 or c0 >= n_cols:
        return 0
    n = 0
    stamp[r0, c0] = stamp_id
    out_r[n] = r0
    out_c[n] = c0
    n += 1
    if cells[r0, c0] == _OCCUPIED:
        return n
    for k in range(cos_a.shape[0]):
        step_c, t_max_c, t_delta_c = _axis_setup(col_f, cos_a[k])
        step_r, t_max_r, t_delta_r = _axis_setup(row_f, sin_a[k])
        r = r0
        c = c0
        while True:
            ok, r, c, t_max_r, t_max_c = _advance(r, c, step_r, step_c, t_max_r, t_max_c,
                                                  t_delta_r, t_delta_c, range_cells)
            if not ok:
                break
            if r < 0 or r >= n_rows or c < 0 or c >= n_cols:
                break
            if stamp[r, c] != stamp_id:
                stamp[r, c] = stamp_id
                out_r[n] = r
                out_c[n] = c
                n += 1
            if cells[r, c] == _OCCUPIED:
                break
    return n


@njit(cache=True)
def _count_visible_unknown(cells, rows_f, cols_f, range_cells, cos_a, sin_a):
    n_points = rows_f.shape[0]
    counts = np.zeros(n_points, dtype=np.int64)
    stamp = np.full(cells.shape, -1, dtype=np.int64)
    out_r = np.empty(cells.size, dtype=np.int64)
    out_c = np.empty(cells.size, dtype=np.int64)
    for i in range(n_points):
        n = _visible_cells(cells, rows_f[i], cols_f[i], range_cells, cos_a, sin_a, stamp, i, out_r, out_c)
        total = 0
        for j in range(n):
            if cells[out_r[j], out_c[j]] == _UNKNOWN:
                total += 1
        counts[i] = total
    return counts


@njit(cache=True)
def _visible_mask(cells, row_f, col_f, range_cells, cos_a, sin_a):
    stamp = np.full(cells.shape, -1, dtype=np.int64)
    out_r = np.empty(cells.size, dtype=np.int64)
    out_c = np.empty(cells.size, dtype=np.int64)
    n = _visible_cells(cells, row_f, col_f, range_cells, cos_a, sin_a, stamp, 0, out_r, out_c)
    mask = np.zeros(cells.shape, dtype=np.bool_)
    for j in range(n):
        mask[out_r[j], out_c[j]] = True
    return mask


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------
def _check_map(name: str, cells: np.ndarray, shape: tuple[int, ...] | None = None) -> None:
    if not isinstance(cells, np.ndarray) or cells.ndim != 2 or cells.dtype != np.uint8:
        got = f"{cells.dtype} {cells.shape}" if isinstance(cells, np.ndarray) else type(cells).__name__
        raise InputError(f"{name} must be a 2-D uint8 CellState array, got {got}")
    if shape is not None and cells.shape != shape:
        raise InputError(f"{name} has shape {cells.shape}, expected the truth shape {shape}")


class Lidar:
    """A lidar in a map frame (``resolution_m``, ``origin_m`` as in :class:`~genexplore.world.grid.OccupancyGrid`)."""

    def __init__(self, config: LidarConfig, resolution_m: float, origin_m: tuple[float, float] = (0.0, 0.0)):
        check_positive("resolution_m", resolution_m)
        self.config = config
        self.resolution_m = float(resolution_m)
        self.origin_m = (float(origin_m[0]), float(origin_m[1]))
        self.range_cells = config.range_m / self.resolution_m
        self.cos_a, self.sin_a = ray_directions(config.n_rays)
        self._no_mask = np.zeros((1, 1), dtype=np.bool_)
        self._no_blocks = np.zeros((1, 1), dtype=np.int64)

    def to_cell_f(self, x_m: float, y_m: float) -> tuple[float, float]:
        """World metres to fractional (row_f, col_f) cell coordinates."""
        return (
            (float(y_m) - self.origin_m[1]) / self.resolution_m,
            (float(x_m) - self.origin_m[0]) / self.resolution_m,
        )

    def scan(
        self,
        truth_cells: np.ndarray,
        x_m: float,
        y_m: float,
        observed: np.ndarray,
        *more_observed: np.ndarray,
        count_within: np.ndarray | None = None,
    ) -> int:
        """Scan the truth from (x_m, y_m); fuse the seen cells into ``observed`` and each extra map.

        ``observed`` is the team map, ``more_observed`` are e.g. the robots' own maps; all are
        updated in place.  Returns the number of cells of ``observed`` that were unknown
        before and are known now; with ``count_within`` (a boolean mask, e.g. the observable
        cells) only newly known cells inside the mask are counted, so coverage can be tracked
        incrementally at no extra cost.
        """
        _check_map("truth_cells", truth_cells)
        shape = truth_cells.shape
        _check_map("observed", observed, shape)
        for i, extra in enumerate(more_observed):
            _check_map(f"more_observed[{i}]", extra, shape)
        row_f, col_f = self.to_cell_f(x_m, y_m)
        if not (0.0 <= row_f < shape[0] and 0.0 <= col_f < shape[1]):
            raise InputError(
                f"lidar pose ({x_m}, {y_m}) m lies outside the map "
                f"(x in [{self.origin_m[0]}, {self.origin_m[0] + shape[1] * self.resolution_m}), "
                f"y in [{self.origin_m[1]}, {self.origin_m[1] + shape[0] * self.resolution_m}))"
            )
        if count_within is None:
            within, use_within = self._no_mask, False
        else:
            if not isinstance(count_within, np.ndarray) or count_within.shape != shape:
                raise InputError(f"count_within must be a boolean array of shape {shape}")
            within, use_within = count_within.astype(np.bool_, copy=False), True
        args = (truth_cells, row_f, col_f, self.range_cells, self.cos_a, self.sin_a)
        newly = scan_kernel(*args, observed, within, use_within, self._no_blocks, -1)
        for extra in more_observed:
            scan_kernel(*args, extra, self._no_mask, False, self._no_blocks, -1)
        return int(newly)


def count_visible_unknown(
    observed_cells: np.ndarray,
    rows_f: np.ndarray,
    cols_f: np.ndarray,
    range_cells: float,
    n_rays: int,
) -> np.ndarray:
    """For each query point, how many unknown cells a scan from it would see on the current map.

    Used by the "visible entropy" reward.  Rays are cast on ``observed_cells`` with unknown and
    free cells transparent and occupied cells opaque; each unknown cell is counted once per
    point.  ``rows_f``/``cols_f`` are fractional cell coordinates (cell ``[r, c]`` spans
    ``[r, r+1) x [c, c+1)``; its centre is ``(r + 0.5, c + 0.5)``).  Returns int64 counts, one
    per point; points outside the map see nothing (0).
    """
    _check_map("observed_cells", observed_cells)
    rows = np.ascontiguousarray(rows_f, dtype=np.float64).ravel()
    cols = np.ascontiguousarray(cols_f, dtype=np.float64).ravel()
    if rows.shape != cols.shape:
        raise InputError(f"rows_f and cols_f must have the same size, got {rows.size} and {cols.size}")
    check_positive("range_cells", range_cells)
    cos_a, sin_a = ray_directions(LidarConfig(n_rays=n_rays).n_rays)
    return _count_visible_unknown(observed_cells, rows, cols, float(range_cells), cos_a, sin_a)


def visible_mask(cells: np.ndarray, row_f: float, col_f: float, range_cells: float, n_rays: int) -> np.ndarray:
    """Boolean mask of the cells a scan from (row_f, col_f) reaches on ``cells``.

    Occupied cells are opaque (the first one on each ray is included), all others transparent,
    so on a ground truth this is exactly the set of cells :meth:`Lidar.scan` marks.
    """
    _check_map("cells", cells)
    check_positive("range_cells", range_cells)
    cos_a, sin_a = ray_directions(LidarConfig(n_rays=n_rays).n_rays)
    return _visible_mask(cells, float(row_f), float(col_f), float(range_cells), cos_a, sin_a)


@njit(cache=True)
def _missed_unknown(cells, rows_f, cols_f, range_cells, off_r, off_c, out):  # fmt: skip
    """Mark in ``out`` the unknown cells on a clear line from a point: the straight walk from
    the point to the cell's centre passes only through free cells and cells already marked, and
    enters the cell within ``range_cells``.  ``off_r``/``off_c``: cell offsets sorted by
    distance, so every cell a walk crosses was decided before the walk's target."""
    n_rows, n_cols = cells.shape
    n_marked = 0
    for i in range(rows_f.shape[0]):
        row_f = rows_f[i]
        col_f = cols_f[i]
        r0 = int(math.floor(row_f))
        c0 = int(math.floor(col_f))
        if r0 < 0 or r0 >= n_rows or c0 < 0 or c0 >= n_cols or cells[r0, c0] != _FREE:
            continue
        for k in range(off_r.shape[0]):
            r = r0 + off_r[k]
            c = c0 + off_c[k]
            if r < 0 or r >= n_rows or c < 0 or c >= n_cols or cells[r, c] != _UNKNOWN or out[r, c]:
                continue
            # the walk is 4-connected, so it enters the cell from one of its 4 neighbours, which
            # it must have passed (free or marked): without such a neighbour now (nothing in
            # ``out`` changes during a walk) the walk would stop short, so it is not walked
            if not ((r > 0 and (cells[r - 1, c] == _FREE or out[r - 1, c]))
                    or (r + 1 < n_rows and (cells[r + 1, c] == _FREE or out[r + 1, c]))
                    or (c > 0 and (cells[r, c - 1] == _FREE or out[r, c - 1]))
                    or (c + 1 < n_cols and (cells[r, c + 1] == _FREE or out[r, c + 1]))):
                continue
            dr = r + 0.5 - row_f
            dc = c + 0.5 - col_f
            dist = math.sqrt(dr * dr + dc * dc)
            step_c, t_max_c, t_delta_c = _axis_setup(col_f, dc / dist)
            step_r, t_max_r, t_delta_r = _axis_setup(row_f, dr / dist)
            rr = r0
            cc = c0
            while True:
                ok, rr, cc, t_max_r, t_max_c = _advance(rr, cc, step_r, step_c, t_max_r, t_max_c,
                                                        t_delta_r, t_delta_c, range_cells)
                if not ok or rr < 0 or rr >= n_rows or cc < 0 or cc >= n_cols:
                    break
                if rr == r and cc == c:
                    out[r, c] = True
                    n_marked += 1
                    break
                if cells[rr, cc] != _FREE and not out[rr, cc]:
                    break
    return n_marked


_DISC_OFFSETS: dict[float, tuple[np.ndarray, np.ndarray]] = {}


def _disc_offsets(range_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell offsets within ``range_cells + 1`` of a cell, nearest first (cached per range)."""
    if range_cells not in _DISC_OFFSETS:
        reach = int(math.ceil(range_cells)) + 1
        dr, dc = np.mgrid[-reach:reach + 1, -reach:reach + 1]
        d = np.hypot(dr, dc).ravel()
        keep = (d > 0) & (d <= range_cells + 1.0)
        order = np.argsort(d[keep], kind="stable")
        _DISC_OFFSETS[range_cells] = (dr.ravel()[keep][order].astype(np.int64),
                                      dc.ravel()[keep][order].astype(np.int64))
    return _DISC_OFFSETS[range_cells]


def missed_unknown(observed_cells: np.ndarray, rows_f: np.ndarray, cols_f: np.ndarray, range_cells: float,
                   out: np.ndarray | None = None) -> np.ndarray:
    """Unknown cells that a scan from one of the points should have seen but did not.

    A scan casts a finite number of rays, so beyond ``resolution / (2 pi / n_rays)`` from the
    sensor (5.7 m for 0.1 m cells and 360 rays) thin slivers between neighbouring rays stay
    unknown although nothing hides them.  A cell is *missed* from a point when it is unknown,
    lies within ``range_cells`` and the straight walk from the point to its centre crosses only
    free cells and missed ones (on ``observed_cells``, the team map: every free cell on it is
    truly free and every missed one lies in the open between rays, so a ray in exactly that
    direction would have reached the cell).  Scanning again from the same place cannot resolve
    it.  The mission uses this to stop counting the uncertainty of such cells
    (``MissionConfig.resolvable_only``).

    ``rows_f``/``cols_f``: fractional cell coordinates of the scan points (see
    :func:`count_visible_unknown`).  ``out`` (bool, the map's shape) is updated in place and
    returned, so marks accumulate over a trial; points not on a free cell are skipped.
    """
    _check_map("observed_cells", observed_cells)
    rows = np.ascontiguousarray(rows_f, dtype=np.float64).ravel()
    cols = np.ascontiguousarray(cols_f, dtype=np.float64).ravel()
    if rows.shape != cols.shape:
        raise InputError(f"rows_f and cols_f must have the same size, got {rows.size} and {cols.size}")
    range_cells = check_positive("range_cells", range_cells)
    if out is None:
        out = np.zeros(observed_cells.shape, dtype=np.bool_)
    elif out.shape != observed_cells.shape or out.dtype != np.bool_:
        raise InputError(f"out must be a boolean array of shape {observed_cells.shape}")
    off_r, off_c = _disc_offsets(range_cells)
    _missed_unknown(observed_cells, rows, cols, range_cells, off_r, off_c, out)
    return out
