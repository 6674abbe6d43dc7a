"""The paper's data-generation robots: a potential-field bounce walk that takes coverage snapshots.

Paper ("Training Set"): three robots start at random places on the map edge, heading towards
the centre with a random spread; they drive in their desired heading, avoid obstacles with a
potential field, set a new random direction at a local minimum or a map edge, and keep
bouncing until the map is explored.  A lidar uncovers cells as they move, and a snapshot of the
team map is taken each time the coverage passes a threshold (every 10 % for training data,
20/35/50/65/80 % for test data).

Decisions the paper leaves open (tested in ``tests/datagen/test_robots.py``):

* **Obstacles for avoidance are the true ones.** The potential field and the collision check
  use the ground truth (the paper's simulator was a data generator, not a navigation stack).
  The field is the Euclidean distance transform of the true obstacles and its gradient,
  computed once per map; the repulsion grows linearly from 0 at ``repulsion_range_m`` to
  ``repulsion_gain`` at the robot's clearance and points up the distance gradient.
* **Hard constraints.** A move is taken only if the straight segment to the new position
  passes through no occupied cell (4-connected grid traversal), the new position lies inside
  the map, and the new cell's distance to the nearest obstacle is at least the clearance
  ``robot_radius_m + res/2`` (the robot disc does not overlap an obstacle cell).  A refused move
  leaves the robot in place and triggers a new heading.
* **New headings.** At a map edge: towards the map centre plus a uniform spread of +-90 deg
  (a new random direction that points back into the map).  At a local minimum (a blocked
  move, or less than ``stuck_progress`` of the possible distance covered over the last
  ``stuck_window_steps`` steps): uniform in [0, 2 pi).
* **Fusion and coverage.** Observations are fused perfectly into one team map (robots' own
  maps are not needed for data generation).  Coverage is the fraction of observable cells
  (``genexplore.world.grid.observable_mask``) known, tracked incrementally by the lidar kernel.
  Robots do not collide with each other.
* **Snapshots.** A snapshot is taken after the step at which coverage first reaches a level;
  if one step passes several levels they share the same map and record the actual coverage.
  Levels never reached before the stop are absent from the rollout.
* **Stopping.** At ``stop_coverage``, at ``max_time_s``, or (``stop_at_last_level``, the
  default) as soon as the last requested level is captured, since the data engine needs
  nothing after it.

The whole step loop (field look-up, collision check, lidar) runs in one numba kernel; Python
only regains control to take snapshots and frames.  The lidar is most of the time (the walk
about 2 %), so a scan is skipped when no cell in its reach is left to see, and the others cast
only the rays that can still enter an unknown cell (:func:`~genexplore.robot.lidar.scan_pending_kernel`);
both give exactly the maps of scanning every step with every ray.  What every rollout on one
map shares (potential field, start cells, scan blocks) is computed once (:func:`map_field`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit

from genexplore.core.config import check_bool, check_int, check_number, check_positive, check_range
from genexplore.core.errors import InputError
from genexplore.robot.lidar import (
    LidarConfig,
    inverse_directions,
    ray_directions,
    scan_kernel,
    scan_pending_kernel,
)
from genexplore.world.grid import OCCUPIED, OccupancyGrid, dilate_cross, observable_mask
from genexplore.world.starts import clearance_cells, edge_start_cells, obstacle_distance, region_start_cells

TRAIN_LEVELS: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
TEST_LEVELS: tuple[float, ...] = (0.2, 0.35, 0.5, 0.65, 0.8)
#: Fastest accepted robot (m/s); faster is a unit mistake (km/h or mm/s for m/s).
MAX_SPEED_MPS = 100.0
#: Smallest map side (cells) a rollout accepts: the potential field's gradient
#: (``numpy.gradient``) needs two cells along each axis.
MIN_ROLLOUT_SIDE_CELLS = 2


@dataclass(frozen=True)
class BounceConfig:
    """Parameters of the bounce-walk robots (speed is not given in the paper; 2 m/s here)."""

    n_robots: int = 3
    speed_mps: float = 2.0
    dt_s: float = 0.25
    heading_spread_rad: float = math.pi / 4
    robot_radius_m: float = 0.5
    repulsion_range_m: float = 2.0
    repulsion_gain: float = 2.0
    stuck_window_steps: int = 8
    stuck_progress: float = 0.25
    stop_coverage: float = 0.99
    max_time_s: float = 1800.0
    stop_at_last_level: bool = True

    def __post_init__(self) -> None:
        check_int("n_robots", self.n_robots, 1, 64)
        # upper bounds catch unit mistakes: 100 m/s is faster than any ground robot, and a
        # step of a minute or more skips whole streets between scans
        check_number("speed_mps", self.speed_mps, low=0.0, high=MAX_SPEED_MPS)
        check_number("dt_s", self.dt_s, low=0.0, high=60.0)
        for name in ("speed_mps", "dt_s", "repulsion_gain", "max_time_s"):
            check_positive(name, getattr(self, name))
        check_range("heading_spread_rad", self.heading_spread_rad, 0.0, math.pi)
        check_range("robot_radius_m", self.robot_radius_m, 0.0, 100.0)
        check_range("repulsion_range_m", self.repulsion_range_m, 0.0, 1000.0)
        check_int("stuck_window_steps", self.stuck_window_steps, 1, 10_000)
        check_range("stuck_progress", self.stuck_progress, 0.0, 1.0)
        check_range("stop_coverage", self.stop_coverage, 0.0, 1.0)
        if self.stop_coverage == 0.0:
            raise InputError("stop_coverage must be in (0, 1], got 0.0")
        check_bool("stop_at_last_level", self.stop_at_last_level)
        if self.max_time_s / self.dt_s > 1_000_000:
            raise InputError(
                f"max_time_s / dt_s must be at most 1000000 steps, got {self.max_time_s} / {self.dt_s}"
            )

    @property
    def max_steps(self) -> int:
        return int(math.ceil(self.max_time_s / self.dt_s - 1e-9))


@dataclass(frozen=True, eq=False)
class Snapshot:
    """The team map when coverage first reached ``level`` (``coverage`` is the actual value)."""

    level: float
    coverage: float
    time_s: float
    step: int
    cells: np.ndarray  # uint8 CellState copy of the team map


@dataclass(frozen=True, eq=False)
class Rollout:
    """One exploration rollout: its snapshots, robot paths and (optionally) map frames."""

    snapshots: tuple[Snapshot, ...]
    paths_m: np.ndarray  # float32 [n_robots, T, 2], world (x, y) after each step; T = steps + 1
    final_coverage: float
    time_s: float
    frames: tuple[np.ndarray, ...] = ()  # team map every `frame_every` steps (step 0 first)


# --------------------------------------------------------------------------------------------
# numba kernels (fractional cell coordinates: row_f = y / res, col_f = x / res)
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _segment_free(truth, r0f, c0f, r1f, c1f):
    """True when the straight segment between two in-map points crosses no occupied cell."""
    r = int(math.floor(r0f))
    c = int(math.floor(c0f))
    r_end = int(math.floor(r1f))
    c_end = int(math.floor(c1f))
    if truth[r, c] == 2:
        return False
    dr = r1f - r0f
    dc = c1f - c0f
    if dc > 0.0:
        step_c, t_c, dt_c = 1, (c + 1.0 - c0f) / dc, 1.0 / dc
    elif dc < 0.0:
        step_c, t_c, dt_c = -1, (c0f - c) / (-dc), -1.0 / dc
    else:
        step_c, t_c, dt_c = 0, math.inf, math.inf
    if dr > 0.0:
        step_r, t_r, dt_r = 1, (r + 1.0 - r0f) / dr, 1.0 / dr
    elif dr < 0.0:
        step_r, t_r, dt_r = -1, (r0f - r) / (-dr), -1.0 / dr
    else:
        step_r, t_r, dt_r = 0, math.inf, math.inf
    # parameter t runs over [0, 1] along the segment; stop at the end cell
    n_left = abs(r_end - r) + abs(c_end - c)
    for _ in range(n_left):
        # the walk stays inside the box of the two end cells even when rounding ties
        if r == r_end or (c != c_end and t_c < t_r):
            c += step_c
            t_c += dt_c
        else:
            r += step_r
            t_r += dt_r
        if truth[r, c] == 2:
            return False
    return True


@njit(cache=True)
def _blocks_pending(block_left, block_shift, row_f, col_f, reach_cells):
    """True when a block overlapping the square of half-side ``reach_cells`` still has cells to see."""
    n_br, n_bc = block_left.shape
    b_r0 = max(int(row_f - reach_cells), 0) >> block_shift
    b_r1 = min(int(row_f + reach_cells) >> block_shift, n_br - 1)
    b_c0 = max(int(col_f - reach_cells), 0) >> block_shift
    b_c1 = min(int(col_f + reach_cells) >> block_shift, n_bc - 1)
    for br in range(b_r0, b_r1 + 1):
        for bc in range(b_c0, b_c1 + 1):
            if block_left[br, bc] > 0:
                return True
    return False


@njit(cache=True)
def _advance(
    truth, dist, grad_r, grad_c, observable, observed,
    pos, heading, last_turn, path,
    step, step_end, known, need_known,
    speed_cells, clearance_cells, rep_range_cells, rep_gain,
    stuck_window, stuck_dist_cells, range_cells, cos_a, sin_a, block_left, block_shift, rng,
    pending_only, ray_reach, inv_cos, inv_sin,
):  # fmt: skip
    """Run whole steps from ``step`` until ``step_end`` or until ``known >= need_known``.

    Updates ``pos``, ``heading``, ``last_turn``, ``path`` (positions after each step), the team
    map ``observed`` and ``block_left`` in place; returns ``(step, known)``.  A scan is skipped
    when no cell of ``observable`` (the scan mask, :attr:`MapField.scan_mask`) within its reach
    is still unknown (it could not change the map); with ``pending_only`` the others cast only
    the rays that can (:func:`~genexplore.robot.lidar.scan_pending_kernel`, scratch ``ray_reach``).
    """
    n_rows, n_cols = truth.shape
    n_robots = pos.shape[0]
    centre_r = 0.5 * n_rows
    centre_c = 0.5 * n_cols
    while step < step_end and known < need_known:
        for i in range(n_robots):
            pr = pos[i, 0]
            pc = pos[i, 1]
            cr = int(pr)
            cc = int(pc)
            vr = math.sin(heading[i])
            vc = math.cos(heading[i])
            d = dist[cr, cc]
            if d < rep_range_cells:
                g = math.hypot(grad_r[cr, cc], grad_c[cr, cc])
                if g > 0.0:
                    strength = rep_gain * (rep_range_cells - d) / (rep_range_cells - clearance_cells)
                    vr += strength * grad_r[cr, cc] / g
                    vc += strength * grad_c[cr, cc] / g
            norm = math.hypot(vr, vc)
            scale = speed_cells / norm if norm > 1.0 else speed_cells
            nr = pr + scale * vr
            nc = pc + scale * vc
            if nr < 0.0 or nr >= n_rows or nc < 0.0 or nc >= n_cols:
                # map edge: a new random heading back into the map
                toward = math.atan2(centre_r - pr, centre_c - pc)
                heading[i] = toward + rng.uniform(-0.5 * math.pi, 0.5 * math.pi)
                last_turn[i] = step
            elif dist[int(nr), int(nc)] < clearance_cells or not _segment_free(truth, pr, pc, nr, nc):
                # blocked: a local minimum of the field
                heading[i] = rng.uniform(0.0, 2.0 * math.pi)
                last_turn[i] = step
            else:
                pos[i, 0] = nr
                pos[i, 1] = nc
            if step - last_turn[i] >= stuck_window:
                back = path[i, step + 1 - stuck_window]
                if math.hypot(pos[i, 0] - back[0], pos[i, 1] - back[1]) < stuck_dist_cells:
                    heading[i] = rng.uniform(0.0, 2.0 * math.pi)
                    last_turn[i] = step
            if not _blocks_pending(block_left, block_shift, pos[i, 0], pos[i, 1], range_cells + 2.0):
                continue
            if pending_only:
                known += scan_pending_kernel(
                    truth, pos[i, 0], pos[i, 1], range_cells, cos_a, sin_a, inv_cos, inv_sin,
                    observed, observable, block_left, block_shift, ray_reach, *_GROUP_LIMITS,
                )  # fmt: skip
            else:
                known += scan_kernel(
                    truth, pos[i, 0], pos[i, 1], range_cells, cos_a, sin_a,
                    observed, observable, True, block_left, block_shift,
                )  # fmt: skip
        step += 1
        for i in range(n_robots):
            path[i, step, 0] = pos[i, 0]
            path[i, step, 1] = pos[i, 1]
    return step, known


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------
_BLOCK_SHIFT = 3  # 8 x 8-cell blocks for skipping scans that cannot see anything new
_GROUP_LIMITS = (2, 8, 32)
"""``cell_limit, group_limit, block_limit`` of :func:`~genexplore.robot.lidar.scan_pending_kernel`: a
block with at most 2 cells still to see bounds the rays cell by cell, with up to 8 by 2 x 2
groups, up to 32 by 4 x 4 groups, with more as a whole (fastest of those tried on town maps;
the result does not depend on them)."""


def _block_counts(mask: np.ndarray, shift: int) -> np.ndarray:
    """Number of true cells of ``mask`` in each ``2**shift``-square block (int64)."""
    size = 1 << shift
    n_br = -(-mask.shape[0] // size)
    n_bc = -(-mask.shape[1] // size)
    padded = np.zeros((n_br * size, n_bc * size), dtype=np.int64)
    padded[: mask.shape[0], : mask.shape[1]] = mask
    return padded.reshape(n_br, size, n_bc, size).sum(axis=(1, 3))


def start_cells(truth: OccupancyGrid, config: BounceConfig = BounceConfig()) -> np.ndarray:
    """Candidate start cells ``[k, 2]`` (row, col) of the bounce walk: free edge cells with
    room for a robot (:func:`genexplore.world.starts.edge_start_cells`)."""
    return edge_start_cells(truth, config.n_robots, config.robot_radius_m)


def _enterable(cells: np.ndarray) -> np.ndarray:
    """Cells a lidar ray can enter: the non-occupied cells and the occupied cells 4-adjacent to
    one (a ray moves between 4-adjacent cells and stops in the first occupied one).  An
    occupied cell touching free space only at a corner (inside a concave building corner) is
    observable by :func:`~genexplore.world.grid.observable_mask` but never seen."""
    return dilate_cross(cells != OCCUPIED)


def _level_counts(levels: Sequence[float], n_observable: int) -> tuple[np.ndarray, np.ndarray]:
    """Sorted levels and, for each, the least number of known observable cells reaching it."""
    arr = np.asarray(list(levels), dtype=np.float64)
    if arr.ndim != 1 or not np.all(np.isfinite(arr)) or np.any((arr <= 0) | (arr > 1)):
        raise InputError(f"snapshot levels must be coverage fractions in (0, 1], got {list(levels)!r}")
    if np.unique(arr).size != arr.size:
        raise InputError(f"snapshot levels must be distinct, got {list(levels)!r}")
    arr = np.sort(arr)
    need = np.ceil(arr * n_observable - 1e-9).astype(np.int64)
    return arr, np.maximum(need, 1)


def _targets(levels: Sequence[float], n_observable: int, config: BounceConfig) -> tuple[np.ndarray, np.ndarray, int]:
    """Sorted levels, the known-cell count reaching each, and the count at which a rollout stops
    (``stop_coverage``, or the last level with ``stop_at_last_level``)."""
    levels_arr, level_need = _level_counts(levels, n_observable)
    stop_need = int(np.ceil(config.stop_coverage * n_observable - 1e-9))
    if config.stop_at_last_level and levels_arr.size:
        stop_need = min(stop_need, int(level_need[-1]))
    return levels_arr, level_need, max(stop_need, 1)


def _paths_m(truth: OccupancyGrid, cells_rc: np.ndarray, steps: int) -> np.ndarray:
    """Robot paths ``float32 [n, steps + 1, 2]`` in world (x, y) from fractional (row, col)."""
    res = truth.resolution_m
    xy = np.empty((cells_rc.shape[0], steps + 1, 2), dtype=np.float32)
    xy[..., 0] = truth.origin_m[0] + cells_rc[:, : steps + 1, 1] * res
    xy[..., 1] = truth.origin_m[1] + cells_rc[:, : steps + 1, 0] * res
    return xy


@dataclass(frozen=True, eq=False)
class MapField:
    """What every rollout on one map shares: the potential field, start cells and scan blocks."""

    dist: np.ndarray  # float64 [H, W], cells to the nearest true obstacle
    grad_r: np.ndarray  # float64 [H, W], its gradient along rows
    grad_c: np.ndarray  # float64 [H, W], ... and columns
    start_cells: np.ndarray  # int [k, 2], see start_cells
    scan_mask: np.ndarray  # bool [H, W], the cells the scans count and track (see map_field)
    block_counts: np.ndarray  # int64, scan_mask cells per scan block (_block_counts)
    pending_only: bool  # scans may skip rays (scan_pending_kernel): the observable mask holds
    # every cell a ray can enter


def map_field(truth: OccupancyGrid, config: BounceConfig = BounceConfig(),
              observable: np.ndarray | None = None, *, starts: str = "edge") -> MapField:
    """The :class:`MapField` of ``truth`` (raises like :func:`start_cells` when robots cannot start).

    ``starts``: ``"edge"`` (the paper's towns: free cells on the map's edge) or ``"inside"``
    (a building walled all round has no free edge cell: the cells of its largest free region,
    :func:`genexplore.world.starts.region_start_cells`).

    When ``observable`` holds every cell a ray can enter (:func:`_enterable`; the default mask
    does), the scans track only those enterable cells (``scan_mask``): every cell a scan
    newly knows was entered, so the count of newly known observable cells is the same, while
    observable cells no ray can enter no longer keep scans and rays going in vain
    (:func:`~genexplore.robot.lidar.scan_pending_kernel`).  Otherwise they track ``observable`` and
    cast every ray.
    """
    if starts not in ("edge", "inside"):
        raise InputError(f"starts must be 'edge' or 'inside', got {starts!r}")
    if observable is None:
        observable = observable_mask(truth)
    dist = obstacle_distance(truth)
    grad_r, grad_c = np.gradient(dist)
    enterable = _enterable(truth.cells)
    pending_only = bool(np.all(observable[enterable]))
    scan_mask = enterable if pending_only else observable
    return MapField(
        dist=dist, grad_r=grad_r, grad_c=grad_c,
        start_cells=(edge_start_cells(truth, config.n_robots, config.robot_radius_m, dist)
                     if starts == "edge" else region_start_cells(truth, config.n_robots, config.robot_radius_m)),
        scan_mask=scan_mask,
        block_counts=_block_counts(scan_mask, _BLOCK_SHIFT),
        pending_only=pending_only,
    )


def run_rollout(
    truth: OccupancyGrid,
    levels: Sequence[float],
    rng: np.random.Generator,
    *,
    config: BounceConfig = BounceConfig(),
    lidar: LidarConfig = LidarConfig(),
    observable: np.ndarray | None = None,
    frame_every: int | None = None,
    field: MapField | None = None,
) -> Rollout:
    """Explore ``truth`` with the bounce walk; snapshot the team map at each coverage level.

    ``levels`` are coverage fractions (e.g. :data:`TRAIN_LEVELS`, :data:`TEST_LEVELS`);
    ``observable`` defaults to ``observable_mask(truth)`` (pass it when running several
    rollouts per map); ``frame_every`` keeps a team-map copy every that many steps (for GIFs);
    ``field`` is :func:`map_field` of the same truth, config and observable mask (pass it too
    when running several rollouts per map: it is the same for all of them).
    All randomness comes from ``rng``: one seed gives one rollout.
    """
    if not isinstance(truth, OccupancyGrid):
        raise InputError(f"truth must be an OccupancyGrid, got {type(truth).__name__}")
    if min(truth.shape) < MIN_ROLLOUT_SIDE_CELLS:
        raise InputError(
            f"map of {truth.shape[0]} x {truth.shape[1]} cells is too small for a rollout: the "
            f"robots' potential field needs at least {MIN_ROLLOUT_SIDE_CELLS} cells along each side"
        )
    if observable is None:
        observable = observable_mask(truth)
    elif observable.shape != truth.shape or observable.dtype != np.bool_:
        raise InputError(f"observable must be a boolean mask of shape {truth.shape}")
    if frame_every is not None:
        frame_every = check_int("frame_every", frame_every, 1)
    n_observable = int(observable.sum())
    levels_arr, level_need, stop_need = _targets(levels, n_observable, config)

    if field is None:
        field = map_field(truth, config, observable)
    elif not isinstance(field, MapField) or field.dist.shape != truth.shape:
        raise InputError(f"field must be the MapField of a map of shape {truth.shape}")
    res = truth.resolution_m
    dist, grad_r, grad_c, candidates = field.dist, field.grad_r, field.grad_c, field.start_cells

    n = config.n_robots
    chosen = candidates[rng.choice(len(candidates), size=n, replace=False)]
    pos = chosen.astype(np.float64) + 0.5
    centre = np.array([0.5 * truth.height_cells, 0.5 * truth.width_cells])
    toward = np.arctan2(centre[0] - pos[:, 0], centre[1] - pos[:, 1])
    heading = toward + rng.uniform(-config.heading_spread_rad, config.heading_spread_rad, size=n)
    last_turn = np.zeros(n, dtype=np.int64)
    max_steps = config.max_steps
    path = np.empty((n, max_steps + 1, 2), dtype=np.float64)
    path[:, 0] = pos

    observed = np.zeros(truth.shape, dtype=np.uint8)
    cos_a, sin_a = ray_directions(lidar.n_rays)
    inv_cos, inv_sin = inverse_directions(cos_a, sin_a)
    range_cells = lidar.range_m / res
    cells = np.ascontiguousarray(truth.cells)
    block_left = field.block_counts.copy()
    scan_mask = field.scan_mask
    pending_only = field.pending_only
    ray_reach = np.empty(cos_a.shape[0], dtype=np.float64)
    known = 0
    for i in range(n):
        known += scan_kernel(
            cells, pos[i, 0], pos[i, 1], range_cells, cos_a, sin_a,
            observed, scan_mask, True, block_left, _BLOCK_SHIFT,
        )  # fmt: skip

    speed_cells = config.speed_mps * config.dt_s / res
    clearance = clearance_cells(config.robot_radius_m, res)
    rep_range = max(config.repulsion_range_m / res, clearance + 1e-6)
    stuck_dist = config.stuck_progress * config.stuck_window_steps * speed_cells

    snapshots: list[Snapshot] = []
    frames: list[np.ndarray] = []
    next_level = 0
    step = 0
    while True:
        while next_level < levels_arr.size and known >= level_need[next_level]:
            snapshots.append(
                Snapshot(
                    level=float(levels_arr[next_level]),
                    coverage=known / n_observable,
                    time_s=step * config.dt_s,
                    step=step,
                    cells=observed.copy(),
                )
            )
            next_level += 1
        if frame_every is not None and step % frame_every == 0:
            frames.append(observed.copy())
        if known >= stop_need or step >= max_steps:
            break
        need = stop_need if next_level >= levels_arr.size else min(stop_need, int(level_need[next_level]))
        step_end = max_steps
        if frame_every is not None:
            step_end = min(step_end, (step // frame_every + 1) * frame_every)
        step, known = _advance(
            cells, dist, grad_r, grad_c, scan_mask, observed,
            pos, heading, last_turn, path,
            step, step_end, known, need,
            speed_cells, clearance, rep_range, config.repulsion_gain,
            config.stuck_window_steps, stuck_dist, range_cells, cos_a, sin_a,
            block_left, _BLOCK_SHIFT, rng, pending_only, ray_reach, inv_cos, inv_sin,
        )  # fmt: skip

    return Rollout(
        snapshots=tuple(snapshots),
        paths_m=_paths_m(truth, path, step),
        final_coverage=known / n_observable,
        time_s=step * config.dt_s,
        frames=tuple(frames),
    )


def run_waypoint_rollout(
    truth: OccupancyGrid,
    levels: Sequence[float],
    rng: np.random.Generator,
    *,
    config: BounceConfig = BounceConfig(),
    lidar: LidarConfig = LidarConfig(),
    observable: np.ndarray | None = None,
    field: MapField | None = None,
) -> Rollout:
    """Explore ``truth`` with a random-waypoint walk; snapshot the team map at each level.

    The walk for buildings.  In a floor plan the bounce walk rarely finds a door: from most
    starts it stays in its first room or corridor and never reaches half the building.  Here
    each robot starts on a random cell of ``field.start_cells`` (the map's largest free region
    with room for it; pass ``map_field(..., starts="inside")``), picks a random cell of the
    same set as its goal, drives there along the shortest path through cells with room for it
    (8-connected, on the true map: like the bounce walk, a data generator and not a
    navigation stack), ``config.speed_mps`` per ``config.dt_s``, scanning after every step, and
    picks the next goal on arrival.  Snapshots, fusion, coverage and stopping are as in
    :func:`run_rollout` (the team map is shared, robots do not collide); the potential-field
    and heading parameters of ``config`` are not used.
    """
    from skimage.graph import MCP_Geometric

    if not isinstance(truth, OccupancyGrid):
        raise InputError(f"truth must be an OccupancyGrid, got {type(truth).__name__}")
    if observable is None:
        observable = observable_mask(truth)
    if field is None:
        field = map_field(truth, config, observable, starts="inside")
    n_observable = int(observable.sum())
    levels_arr, level_need, stop_need = _targets(levels, n_observable, config)
    res = truth.resolution_m
    candidates = field.start_cells
    n = config.n_robots
    cells = np.ascontiguousarray(truth.cells)
    passable = np.zeros(truth.shape, dtype=bool)
    passable[candidates[:, 0], candidates[:, 1]] = True
    mcp = MCP_Geometric(np.where(passable, 1.0, np.inf))
    cos_a, sin_a = ray_directions(lidar.n_rays)
    range_cells = lidar.range_m / res
    speed_cells = config.speed_mps * config.dt_s / res
    observed = np.zeros(truth.shape, dtype=np.uint8)
    no_blocks = np.zeros((1, 1), dtype=np.int64)
    scan_mask = observable

    def new_path(start: np.ndarray) -> np.ndarray:
        goal = candidates[int(rng.integers(len(candidates)))]
        mcp.find_costs([tuple(int(v) for v in start)], [tuple(int(v) for v in goal)])
        return np.asarray(mcp.traceback(tuple(int(v) for v in goal)), dtype=np.float64)

    chosen = candidates[rng.choice(len(candidates), size=n, replace=False)]
    pos = chosen.astype(np.float64) + 0.5
    paths = [new_path(c) for c in chosen]
    along = [0.0] * n  # distance travelled along each robot's current path, in cells
    max_steps = config.max_steps
    track = np.empty((n, max_steps + 1, 2), dtype=np.float64)
    track[:, 0] = pos
    known = 0
    for i in range(n):
        known += scan_kernel(cells, pos[i, 0], pos[i, 1], range_cells, cos_a, sin_a,
                             observed, scan_mask, True, no_blocks, -1)
    snapshots: list[Snapshot] = []
    next_level = 0
    step = 0
    while True:
        while next_level < levels_arr.size and known >= level_need[next_level]:
            snapshots.append(Snapshot(level=float(levels_arr[next_level]), coverage=known / n_observable,
                                      time_s=step * config.dt_s, step=step, cells=observed.copy()))
            next_level += 1
        if known >= stop_need or step >= max_steps:
            break
        step += 1
        for i in range(n):
            path = paths[i]
            seg = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
            total = float(seg.sum())
            along[i] += speed_cells
            if along[i] >= total:  # arrived: stand on the goal, choose the next one
                pos[i] = path[-1] + 0.5
                paths[i], along[i] = new_path(path[-1].astype(np.int64)), 0.0
            else:
                cum = np.concatenate([[0.0], np.cumsum(seg)])
                j = int(np.searchsorted(cum, along[i], side="right")) - 1
                t = (along[i] - cum[j]) / max(seg[j], 1e-12)
                pos[i] = path[j] + t * (path[j + 1] - path[j]) + 0.5
            known += scan_kernel(cells, pos[i, 0], pos[i, 1], range_cells, cos_a, sin_a,
                                 observed, scan_mask, True, no_blocks, -1)
        track[:, step] = pos
    return Rollout(snapshots=tuple(snapshots), paths_m=_paths_m(truth, track, step),
                   final_coverage=known / n_observable, time_s=step * config.dt_s, frames=())
