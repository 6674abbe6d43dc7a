"""Task rewards ``c_j`` for the ACBBA allocator, selectable by name.

ACBBA scores a bundle as ``sum_j lambda**tau_j * c_j`` (paper, "Simulated Exploration
Experiments"), so only the relative values of ``c_j`` across tasks, and how they trade off
against the time discount, matter; multiplying every reward by one constant changes no
decision.  Each reward is normalised to ``[0, 1]`` so values are comparable between
settings and in logs:

* ``constant``: every task is worth 1.
* ``visible`` (visible entropy, the information-theoretic baseline): the number of unknown
  cells a scan from the task would see on the current map (rays cast with unknown and free
  cells transparent, occupied cells opaque; :func:`genexplore.robot.lidar.count_visible_unknown`),
  divided by the number of cells the same scan sees from a cell centre on an unobstructed,
  all-unknown map (about ``pi * (range_m / resolution_m)**2`` plus the cells the disc's rim
  cuts): the fraction of the sensor footprint still unknown, 1 in the middle of unknown
  space.
* ``generative`` (generative entropy): the sum of the generative entropy (bits) in a
  ``box_m`` x ``box_m`` box centred on the task's cell (half-width
  ``round(box_m / 2 / resolution_m)`` cells), divided by the number of cells of the full box:
  the mean entropy per cell, with cells outside the map counted as 0 so boxes at the edge are
  not inflated.  Box sums come from one integral image (a summed-area table).

* ``generative-joint`` (joint box entropy, off by default): from the K predicted samples of
  the step, not from a per-cell signal (:class:`JointBoxReward`).  With K samples the cells of
  one building are correlated, so a per-cell entropy summed over a box counts one uncertain
  building once per cell; here each sample's thresholded unknown cells in the box are one
  *outcome*, samples whose outcomes agree on at least ``agreement`` (90 %) of the box's unknown
  cells form one group, and the box's value is the entropy (bits) of the group sizes -- one
  building present in some samples and absent in others is one split, whatever its size --
  times the share of the box's cells the groups disagree on (so a split over one cell weighs
  less than a split over a house), divided by ``log2 K`` to stay in ``[0, 1]``.  With K = 1
  it is 0 (only the fallback below remains), so it needs a sampling predictor or test-time
  augmentation (``MissionConfig.n_samples`` / ``augment``).

A reward is called as ``reward(observed, entropy, task_positions_m) -> [N] float64``; a reward
with ``needs_samples = True`` is also given the step's predictions as ``samples=[K, H, W]``.

**Fallback**.  ACBBA bids on nothing worth 0, so where the ``generative`` signal is
zero at every task (an oracle of the prediction errors, or an entropy that has collapsed) the
robots stop although observable cells remain unknown.  With ``fallback_weight = w > 0`` the
generative reward becomes ``(signal + w * visible) / (1 + w)``, ``visible`` being the visible
entropy reward above (with ``range_m``, ``n_rays``): positive at every task that still sees an
unknown cell, 0 at a task with nothing left to see.  Visible is at most 1, so the fallback
moves a reward by at most ``w`` and only orders tasks whose signals differ by less than that
(the mission default is ``w = 1e-3``); dividing by ``1 + w`` keeps rewards in ``[0, 1]``
and changes no decision.  ``w = 0`` (the default) computes no visibility and gives exactly the
paper's reward.

**Registry.**  :data:`REWARDS` (a :class:`~genexplore.core.registry.Registry`, as for the
predictors and the uncertainty signals) maps each reward name to its factory (a callable taking
the reward's options as keywords, here the dataclasses themselves); it is the one list of names
that the mission config, the CLI and the figures accept.  :func:`register_reward` adds one and
refuses a taken name unless ``replace=True``; installed packages add rewards through the
entry-point group :data:`ENTRY_POINT_GROUP` (built-in names win).  :func:`available_rewards`
lists them, :func:`make_reward` builds one by name.  A reward name must survive ``--rewards
a,b`` and stand as a folder name in an experiment's output, so :func:`register_reward` accepts
only letters, digits and ``_ . + -``.
"""

from __future__ import annotations

import functools
import inspect
import math
import re
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from genexplore.core.config import check_instance, check_int, check_number, check_positive
from genexplore.core.errors import InputError
from genexplore.core.registry import Registry
from genexplore.uncertainty.joint import joint_box_entropy, outcome_groups  # noqa: F401 (re-exported)
from genexplore.world.grid import OccupancyGrid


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
    check_instance("observed", observed, OccupancyGrid)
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
    from genexplore.robot.lidar import count_visible_unknown

    n = 2 * int(math.ceil(range_cells)) + 3
    centre = np.array([n // 2 + 0.5])
    count = count_visible_unknown(np.zeros((n, n), np.uint8), centre, centre, range_cells, n_rays)
    return float(max(int(count[0]), 1))


@dataclass(frozen=True)
class VisibleEntropyReward:
    """Fraction of the sensor disc around the task that is unknown and in line of sight."""

    range_m: float = 10.0
    n_rays: int = 360
    _visible: "VisibleCounts" = field(default_factory=lambda: VisibleCounts(), init=False, repr=False, compare=False)

    name = "visible"
    needs_entropy = False

    def __post_init__(self) -> None:
        check_positive("range_m", self.range_m)
        check_int("n_rays", self.n_rays, 1)

    def __call__(self, observed: OccupancyGrid, entropy: np.ndarray | None, task_positions_m) -> np.ndarray:
        grid = _check_observed(observed)
        return _visible_fraction(grid, _positions(task_positions_m), self.range_m, int(self.n_rays), self._visible)


class VisibleCounts:
    """Visible-unknown counts per task point, kept between calls where the map did not change.

    A scan from a point reads only the cells within its range (plus the cell its last ray
    step ends in), so its count stays valid while no cell within ``ceil(range) + 2`` cells of
    the point changes.  Each call compares the map with the one of the previous call, drops the
    counts of the points near a changed cell (:func:`_near_any`) and
    casts rays only from the points without a count: the same counts as casting from every
    point (:func:`genexplore.robot.lidar.count_visible_unknown` treats every point on its own), at
    the cost of the points near the robots.  Counts of points not asked for are forgotten.
    """

    def __init__(self) -> None:
        self._frame: tuple | None = None
        self._cells: np.ndarray | None = None
        self._counts: dict[tuple[float, float], int] = {}

    def __call__(self, grid: OccupancyGrid, rows_f: np.ndarray, cols_f: np.ndarray, range_cells: float,
                 n_rays: int, pos: np.ndarray) -> np.ndarray:
        from genexplore.robot.lidar import count_visible_unknown

        cells = grid.cells
        frame = (cells.shape, float(range_cells), int(n_rays))
        keys = [(float(x), float(y)) for x, y in pos]
        if frame != self._frame or self._cells is None:
            self._counts = {}
        else:
            changed = cells != self._cells
            ch_r, ch_c = np.nonzero(changed)
            if len(ch_r):
                k = int(math.ceil(range_cells)) + 2
                r = np.floor(rows_f).astype(np.int64)
                c = np.floor(cols_f).astype(np.int64)
                hit = _near_any(r, c, ch_r, ch_c, k, changed)
                self._counts = {key: self._counts[key] for key, h_ in zip(keys, hit)
                                if not h_ and key in self._counts}
            else:
                self._counts = {key: self._counts[key] for key in keys if key in self._counts}
        todo = np.array([key not in self._counts for key in keys], dtype=bool)
        if todo.any():
            fresh = count_visible_unknown(cells, rows_f[todo], cols_f[todo], range_cells, n_rays)
            for i, n in zip(np.flatnonzero(todo), fresh):
                self._counts[keys[i]] = int(n)
        self._frame = frame
        self._cells = cells.copy()
        return np.array([self._counts[key] for key in keys], dtype=np.int64)


def _near_any(r: np.ndarray, c: np.ndarray, ch_r: np.ndarray, ch_c: np.ndarray, k: int,
              changed: np.ndarray) -> np.ndarray:
    """Whether a changed cell (``ch_r``, ``ch_c``: the cells of the mask ``changed``) lies in the
    square of half-width ``k`` cells around each point's cell (``r``, ``c``).

    A few changed cells (a scan's worth) are compared with the points near their bounding box
    directly; many (a whole new map) go through a summed-area table of ``changed``, whose cost
    is the map's size.  Both give the same answer."""
    near = (r >= ch_r.min() - k) & (r <= ch_r.max() + k) & (c >= ch_c.min() - k) & (c <= ch_c.max() + k)
    idx = np.flatnonzero(near)
    if len(idx) * len(ch_r) <= 1 << 20:
        hit = np.zeros(len(r), dtype=bool)
        if len(idx):
            hit[idx] = ((np.abs(ch_r[None, :] - r[idx, None]) <= k)
                        & (np.abs(ch_c[None, :] - c[idx, None]) <= k)).any(axis=1)
        return hit
    h, w = changed.shape
    sat = np.zeros((h + 1, w + 1), dtype=np.int64)
    np.cumsum(np.cumsum(changed, axis=0), axis=1, out=sat[1:, 1:])
    r0, r1 = np.clip(r - k, 0, h), np.clip(r + k + 1, 0, h)
    c0, c1 = np.clip(c - k, 0, w), np.clip(c + k + 1, 0, w)
    return (sat[r1, c1] - sat[r0, c1] - sat[r1, c0] + sat[r0, c0]) > 0


def _visible_fraction(grid: OccupancyGrid, pos: np.ndarray, range_m: float, n_rays: int,
                      cache: VisibleCounts | None = None) -> np.ndarray:
    from genexplore.robot.lidar import count_visible_unknown

    if len(pos) == 0:
        return np.zeros(0)
    res = grid.resolution_m
    # fractional cell coordinates: the scan starts at the task's exact point (as a robot
    # standing there would), not at its cell centre, which the grid's integer
    # world_to_cell would give
    rows_f = (pos[:, 1] - grid.origin_m[1]) / res
    cols_f = (pos[:, 0] - grid.origin_m[0]) / res
    range_cells = range_m / res
    if cache is None:
        counts = count_visible_unknown(grid.cells, rows_f, cols_f, range_cells, n_rays)
    else:
        counts = cache(grid, rows_f, cols_f, range_cells, n_rays, pos)
    return np.asarray(counts, dtype=np.float64) / _open_footprint_cells(range_cells, n_rays)


@dataclass(frozen=True)
class UncertaintyBoxReward:
    """The ``generative`` reward: the mean uncertainty (bits per cell) of the mission's signal
    in a ``box_m`` square centred on the task (the paper's "total generative entropy in a box";
    the signal is whichever the mission runs, the predictive entropy by default).

    ``fallback_weight > 0`` mixes in the visible entropy reward (``range_m``, ``n_rays``) so a
    signal that is zero everywhere still leads the robots to unknown space (module docstring).
    """

    box_m: float = 10.0
    fallback_weight: float = 0.0
    range_m: float = 10.0
    n_rays: int = 360
    _visible: "VisibleCounts" = field(default_factory=lambda: VisibleCounts(), init=False, repr=False, compare=False)

    name = "generative"
    needs_entropy = True

    def __post_init__(self) -> None:
        check_positive("box_m", self.box_m)
        check_number("fallback_weight", self.fallback_weight, low=0.0, high=1.0)
        check_positive("range_m", self.range_m)
        check_int("n_rays", self.n_rays, 1)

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
        half = max(0, int(round(self.box_m / 2.0 / grid.resolution_m)))
        h, w = grid.shape
        sat = np.zeros((h + 1, w + 1))
        np.cumsum(np.cumsum(ent, axis=0), axis=1, out=sat[1:, 1:])
        row, col = grid.world_to_cell(pos[:, 0], pos[:, 1])
        r0 = np.clip(row - half, 0, h)
        r1 = np.clip(row + half + 1, 0, h)
        c0 = np.clip(col - half, 0, w)
        c1 = np.clip(col + half + 1, 0, w)
        total = sat[r1, c1] - sat[r0, c1] - sat[r1, c0] + sat[r0, c0]
        reward = np.maximum(total, 0.0) / float((2 * half + 1) ** 2)
        weight = float(self.fallback_weight)
        if weight > 0.0:
            visible = _visible_fraction(grid, pos, self.range_m, int(self.n_rays), self._visible)
            reward = (reward + weight * visible) / (1.0 + weight)
        return reward


def _box_bounds(grid: OccupancyGrid, pos: np.ndarray, box_m: float):
    """Cell bounds ``(r0, r1, c0, c1, half)`` of the ``box_m`` boxes centred on the tasks' cells."""
    half = max(0, int(round(box_m / 2.0 / grid.resolution_m)))
    h, w = grid.shape
    row, col = grid.world_to_cell(pos[:, 0], pos[:, 1])
    return (np.clip(row - half, 0, h), np.clip(row + half + 1, 0, h),
            np.clip(col - half, 0, w), np.clip(col + half + 1, 0, w), half)


@dataclass(frozen=True)
class JointBoxReward:
    """``generative-joint``: the joint entropy of the K samples' outcomes in the task's box
    (module docstring), ``bits * disagree_cells / box_cells / log2 K`` in ``[0, 1]``.

    ``agreement``: the share of a box's unknown cells two outcomes must agree on to be one
    group (0.9).  ``fallback_weight``, ``range_m``, ``n_rays``: the visible-entropy floor, as
    for ``generative``.  Cells outside the map count as box cells (as for ``generative``), so
    edge boxes are not inflated."""

    box_m: float = 10.0
    agreement: float = 0.9
    fallback_weight: float = 0.0
    range_m: float = 10.0
    n_rays: int = 360
    _visible: "VisibleCounts" = field(default_factory=lambda: VisibleCounts(), init=False, repr=False, compare=False)

    name = "generative-joint"
    needs_entropy = False
    needs_samples = True

    def __post_init__(self) -> None:
        check_positive("box_m", self.box_m)
        check_number("agreement", self.agreement, low=0.0, high=1.0)
        check_number("fallback_weight", self.fallback_weight, low=0.0, high=1.0)
        check_positive("range_m", self.range_m)
        check_int("n_rays", self.n_rays, 1)

    def __call__(self, observed: OccupancyGrid, entropy: np.ndarray | None, task_positions_m, *,
                 samples: np.ndarray | None = None) -> np.ndarray:
        from genexplore.world.grid import UNKNOWN

        grid = _check_observed(observed)
        pos = _positions(task_positions_m)
        if len(pos) == 0:
            return np.zeros(0)
        if samples is None:
            raise InputError("the generative-joint reward needs the step's predicted samples, got samples=None")
        samples = np.asarray(samples)
        if samples.ndim == 2:
            samples = samples[None]
        if samples.ndim != 3 or samples.shape[1:] != grid.shape:
            raise InputError(f"samples must be [K, H, W] with (H, W) = {grid.shape}, got shape {samples.shape}")
        r0, r1, c0, c1, half = _box_bounds(grid, pos, self.box_m)
        bits, disagree = joint_box_entropy(samples, grid.cells == UNKNOWN, r0, r1, c0, c1, self.agreement)
        k = samples.shape[0]
        reward = bits * disagree / float((2 * half + 1) ** 2) / (math.log2(k) if k > 1 else 1.0)
        weight = float(self.fallback_weight)
        if weight > 0.0:
            visible = _visible_fraction(grid, pos, self.range_m, int(self.n_rays), self._visible)
            reward = (reward + weight * visible) / (1.0 + weight)
        return reward


#: Installed packages add rewards under this entry-point group, e.g. in their pyproject.toml:
#: ``[project.entry-points."genexplore.rewards"] mine = "pkg.mod:MyReward"``.
ENTRY_POINT_GROUP = "genexplore.rewards"

#: Reward name -> factory (called with the reward's options as keywords).  The one list of
#: reward names: extend it with :func:`register_reward`, never by editing copies elsewhere.
REWARDS: Registry[Callable[..., Any]] = Registry("reward", entry_point_group=ENTRY_POINT_GROUP)
for _cls in (ConstantReward, VisibleEntropyReward, UncertaintyBoxReward, JointBoxReward):
    REWARDS.register(_cls.name, _cls)
del _cls

# a name must survive "--rewards a,b" and stand as a folder name in the experiment's output
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def available_rewards() -> tuple[str, ...]:
    """The registered reward names, in registration order (installed plug-ins last)."""
    return REWARDS.names()


def register_reward(name: str, factory: Callable[..., Any] | str, *, replace: bool = False) -> None:
    """Register ``factory`` under ``name`` so :func:`make_reward`, the mission, the CLI and the
    figures accept it.

    ``factory(**options)`` returns the reward: a callable
    ``reward(observed, entropy, task_positions_m) -> [N] float64`` (non-negative, ideally in
    ``[0, 1]``) with a ``needs_entropy`` attribute; ``factory`` may also be a lazy
    ``"module:attr"`` target.  A taken name (a built-in reward, or an earlier registration of
    another factory) is refused unless ``replace=True``, so two plug-ins cannot silently take
    one name; registering the same factory again is a no-op.
    """
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InputError(
            f"reward name must be letters, digits and _ . + - (starting with a letter or digit), got {name!r}"
        )
    if not callable(factory) and not isinstance(factory, str):
        raise InputError(f"reward factory for {name!r} must be callable, got {type(factory).__name__}")
    REWARDS.register(name, factory, replace=replace)


def reward_options(name: str) -> tuple[str, ...] | None:
    """The option names the reward ``name`` takes; ``None`` when it takes any (``**kwargs``)."""
    factory = REWARDS.get(name)
    if not callable(factory):  # a lazy target or an entry point naming something else
        raise InputError(f"reward {name!r} is registered as {factory!r}, which is not callable")
    params = inspect.signature(factory).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    return tuple(p.name for p in params if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                      inspect.Parameter.KEYWORD_ONLY))


def make_reward(name: str, *, offer: dict[str, Any] | None = None, **kw):
    """The reward registered as ``name`` (one of :data:`REWARDS`) with options ``kw``.

    ``offer`` holds options passed only to a reward that takes them (e.g. the lidar's
    ``range_m`` and ``n_rays``, which the visible reward and the generative fallback use), so
    the caller need not know which reward wants which; ``kw`` wins over ``offer``.
    """
    allowed = reward_options(name)
    unknown = sorted(set(kw) - set(allowed)) if allowed is not None else []
    if unknown:
        raise InputError(
            f"unknown option(s) {', '.join(unknown)} for reward {name!r}; "
            f"allowed: {', '.join(allowed) if allowed else 'none'}"
        )
    offered = {k: v for k, v in (offer or {}).items() if allowed is None or k in allowed}
    return REWARDS.get(name)(**{**offered, **kw})
