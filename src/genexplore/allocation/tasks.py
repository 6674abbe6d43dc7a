"""Exploration tasks: quasirandom points over the whole map, frontier tasks and (optionally)
tasks where the predicted map is uncertain.

The paper ("Problem Definition and Approach") scatters quasirandom task points over the
entire bounded area at the start, so the allocator can weigh regions and route robots over a
long horizon, and lets a frontier extractor add tasks where space is left uncovered.  The
rules it leaves open are fixed here (tested in ``tests/allocation/test_tasks.py``; the map
kernels behind them, clusters, enclosed regions and covering, are in
:mod:`genexplore.allocation.clusters`):

* **Initial tasks**: ``n_initial`` points of a scrambled Halton or Sobol sequence
  (``scipy.stats.qmc``, scrambled with the given ``numpy.random.Generator``) in the map's
  rectangle.
* **Frontier tasks**: frontier cells are known-free cells 4-adjacent to an unknown cell.
  They are grouped into 8-connected clusters (numbered as ``scipy.ndimage.label`` numbers
  them, :func:`~genexplore.allocation.clusters.label_clusters`); each cluster of at
  least ``min_frontier_cells`` cells proposes one task at its centroid, snapped to the
  cluster's cell nearest to the centroid.  Larger clusters are considered first; a proposal
  within ``min_task_spacing_m`` of any task (old or just added) or within ``reach_radius_m``
  of a robot is skipped.
* **Removal** (each removed task is counted under its reason in ``removal_counts``):
  ``reached``  a robot is within ``reach_radius_m`` of it;
  ``occupied`` its cell is known occupied;
  ``enclosed`` its cell is unknown and lies in an unknown region (4-connected) that touches
  neither the map edge nor any known-free cell: the inside of a building whose walls have
  been seen, which no robot can reach or observe;
  ``observed`` its cell is known and no frontier cell lies within ``done_radius_m``: every
  cell near it that a robot could still uncover from there has been seen, so visiting it
  would add nothing (cells behind walls are not frontier, so they do not keep it alive).
* Task ids are consecutive integers from 0, unique and never reused.

**Retired areas** (off unless :meth:`TaskPool.enable_retirement` is called; the mission turns
it on with ``MissionConfig.retire_tasks``).  A task is *retired* when the mission gives up on
it (:meth:`TaskPool.retire`, counted as ``retired``: it has been a robot's goal far longer than
its travel time and its reward did not fall, :class:`genexplore.mission.loop.TaskLifecycle`)
and, with ``reached=True``, when a robot reached it.  The pool remembers the area of each
retired task, a square of half-width ``radius_m`` centred on it (the reward box's half-width
by default), and how many known cells it held then.  No frontier, uncertainty or covering task
is proposed inside a remembered area until the map near it changes: once at least
``reopen_cells`` more of its cells are known (1 m^2 in the mission) the area is forgotten
(``n_reopened``).  Without this a goal a robot cannot finish (an unknown strip no scan
resolves, a frontier behind a door it does not fit) is re-proposed at the same place the next
period, and the team drives there again: the floor plans' livelock.  Counting known cells (not
changed ones) is enough: a cell once known stays known.

**Covering tasks** (all off in ``TaskConfig()``, the paper's task set, which then
gives exactly the tasks it always gave).  One task per frontier cluster leaves long clusters
along building walls, and small pockets of unknown space, outside every task's reward box, so
the reward can never point the robots there.  Two options close those gaps:

* ``frontier_split``: after the centroid proposals, every frontier cell of a cluster of at
  least ``min_frontier_cells`` cells is *covered*: tasks are added along the cluster until each
  of its cells lies within ``cover_radius_m`` of a task.
* ``uncertainty_tasks``: :meth:`TaskPool.update` is also given a per-cell uncertainty map
  (bits, e.g. the entropy that drives the reward).  Unknown cells whose uncertainty is above
  ``uncertainty_threshold_bits`` and that are not enclosed (see above) are grouped into
  8-connected clusters; each cluster of at least ``min_uncertainty_cells`` cells proposes one
  task at its cell nearest its centroid (clusters with more total uncertainty first; the same
  spacing and robot rules as frontier proposals).  With ``uncertainty_split`` every cell of
  those clusters is covered as well, so a large uncertain region gets tasks spread over it.

Covering is greedy (:func:`~genexplore.allocation.clusters.cover_sites`): take the uncovered
cell nearest to an existing task and put a task at the cell within ``cover_radius_m`` of it
that lies farthest from every task.  Along a wall this
walks outwards with tasks between ``cover_radius_m`` and ``2 * cover_radius_m`` apart, and a
new task is never closer than ``cover_radius_m >= min_task_spacing_m`` to another, so the
spacing rule still holds.  **Guarantee** (after an update that adds tasks): every frontier
cell of a cluster of at least ``min_frontier_cells`` cells (with ``frontier_split``), and
every unknown, non-enclosed cell above the threshold in a cluster of at least
``min_uncertainty_cells`` cells (with ``uncertainty_split``), lies within ``cover_radius_m``
of a task, unless it lies within ``reach_radius_m`` of a robot position given to the update
(a task there would count as reached at once; the robot is observing that spot) or inside a
retired area (below).  Distances
are from the cell's centre to the task's position, so with the reward box half-width
(``box_m / 2``) at least ``cover_radius_m`` every such cell lies in some task's reward box.
The pool only knows the team map, so "unknown observable cells" (which need the ground truth)
are approximated by frontier cells and uncertain unknown cells.  The removal rules apply to
covering tasks unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from genexplore.allocation.clusters import (
    cover_sites,
    enclosed_unknown_mask,
    frontier_mask,
    label_clusters,
    largest_first,
    most_uncertain_first,
    uncertain_unknown_mask,
)
from genexplore.core.config import check_bool, check_choice, check_instance, check_int, check_number, check_positive
from genexplore.core.errors import InputError
from genexplore.world.grid import OCCUPIED, UNKNOWN, OccupancyGrid, _check_cells, cell_to_world, world_to_cell

SAMPLERS = ("halton", "sobol")
REMOVAL_REASONS = ("reached", "occupied", "enclosed", "observed", "retired")

#: Named task sets: option overrides of :class:`TaskConfig` (see :meth:`TaskConfig.preset`).
#: ``paper`` is today's task set (quasirandom + one task per frontier cluster); ``covering``
#: adds the covering tasks of the module docstring with the values they were first measured
#: with (one task per cluster of unknown cells above 0.5 bits, same spacing rules) plus the
#: frontier split.  Which one becomes the mission default is decided by measurement.
TASK_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "covering": {
        "frontier_split": True,
        "uncertainty_tasks": True,
        "uncertainty_threshold_bits": 0.5,
        "min_uncertainty_cells": 1,
        "uncertainty_split": False,
    },
}


class Task(NamedTuple):
    task_id: int
    x_m: float
    y_m: float


@dataclass(frozen=True)
class TaskConfig:
    """Task generation and completion parameters (see the module docstring).

    The covering options (``frontier_split``, ``uncertainty_*``, ``cover_radius_m``) default to
    the paper's task set; :meth:`preset` gives the named alternatives of :data:`TASK_PRESETS`.
    """

    n_initial: int = 40
    sampler: str = "halton"
    frontier: bool = True
    min_frontier_cells: int = 8
    min_task_spacing_m: float = 5.0
    reach_radius_m: float = 1.5
    done_radius_m: float = 5.0
    frontier_split: bool = False
    uncertainty_tasks: bool = False
    uncertainty_threshold_bits: float = 0.5
    min_uncertainty_cells: int = 1
    uncertainty_split: bool = False
    cover_radius_m: float = 5.0

    def __post_init__(self) -> None:
        check_int("n_initial", self.n_initial, 0)
        check_int("min_frontier_cells", self.min_frontier_cells, 1)
        check_int("min_uncertainty_cells", self.min_uncertainty_cells, 1)
        check_choice("sampler", self.sampler, SAMPLERS)
        for name in ("frontier", "frontier_split", "uncertainty_tasks", "uncertainty_split"):
            check_bool(name, getattr(self, name))
        check_positive("min_task_spacing_m", self.min_task_spacing_m, allow_zero=True)
        check_positive("reach_radius_m", self.reach_radius_m)
        check_positive("done_radius_m", self.done_radius_m, allow_zero=True)
        check_number("uncertainty_threshold_bits", self.uncertainty_threshold_bits, low=0.0)
        check_positive("cover_radius_m", self.cover_radius_m)
        if (self.frontier_split or self.uncertainty_split) and self.cover_radius_m < self.min_task_spacing_m:
            # a covering task goes where no task is within cover_radius_m; below the spacing
            # it could land closer to another task than the spacing rule allows
            raise InputError(
                f"cover_radius_m must be >= min_task_spacing_m ({self.min_task_spacing_m!r}) when "
                f"frontier_split or uncertainty_split is on, got {self.cover_radius_m!r}"
            )

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "TaskConfig":
        """The named task set of :data:`TASK_PRESETS`, with further option ``overrides``."""
        check_choice("task preset", name, TASK_PRESETS)
        return cls(**{**TASK_PRESETS[name], **overrides})

    @property
    def covering(self) -> bool:
        """Whether any option beyond the paper's task set is on."""
        return bool(self.frontier_split or self.uncertainty_tasks)


class TaskPool:
    """The current task set; :meth:`update` adds frontier (and covering) tasks and removes
    finished ones.  ``n_frontier_added`` / ``n_uncertainty_added`` count the tasks added by
    each kind (frontier includes ``frontier_split``), ``removal_counts`` the removals."""

    def __init__(self, grid_frame: OccupancyGrid, config: TaskConfig | None, rng: np.random.Generator):
        check_instance("grid_frame", grid_frame, OccupancyGrid)
        check_instance("rng", rng, np.random.Generator)
        if config is not None:
            check_instance("config", config, TaskConfig)
        self.config = config if config is not None else TaskConfig()
        self.shape = grid_frame.shape
        self.resolution_m = grid_frame.resolution_m
        self.origin_m = grid_frame.origin_m
        self.size_m = grid_frame.size_m
        self._next_id = 0
        self._ids = np.zeros(0, dtype=np.int64)
        self._pos = np.zeros((0, 2), dtype=np.float64)
        self.removal_counts = {reason: 0 for reason in REMOVAL_REASONS}
        self.n_frontier_added = 0
        self.n_uncertainty_added = 0
        #: ``(size, row, col)`` of the frontier clusters of at least ``min_frontier_cells`` cells
        #: found by the latest update, largest first (None when it extracted none)
        self.frontier_sites: list[tuple[int, int, int]] | None = None
        # retired areas (module docstring): centres [M, 2] and known cells in each at retirement
        self.retire_half_cells = -1  # < 0: retirement memory off
        self.reopen_cells = 1
        self.remember_reached = False
        self._retired_xy = np.zeros((0, 2), dtype=np.float64)
        self._retired_known = np.zeros(0, dtype=np.int64)
        self.n_reopened = 0
        self.add(self._initial_points(rng))

    # -- retired areas ------------------------------------------------------------------------
    def enable_retirement(self, radius_m: float, reopen_cells: int, *, reached: bool = True) -> None:
        """Remember retired tasks' areas (squares of half-width ``radius_m``) and propose no task
        inside one until ``reopen_cells`` more of its cells are known (module docstring);
        ``reached``: reached tasks' areas too, not only those :meth:`retire` retires."""
        check_positive("radius_m", radius_m)
        check_int("reopen_cells", reopen_cells, 1)
        check_bool("reached", reached)
        self.retire_half_cells = int(round(float(radius_m) / self.resolution_m))
        self.reopen_cells = int(reopen_cells)
        self.remember_reached = bool(reached)

    @property
    def retired_areas_m(self) -> np.ndarray:
        """Centres ``[M, 2]`` of the retired areas still remembered (read-only view)."""
        v = self._retired_xy.view()
        v.flags.writeable = False
        return v

    def _known_in_areas(self, cells: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Known cells in the square of half-width ``retire_half_cells`` around each point."""
        if len(xy) == 0:
            return np.zeros(0, dtype=np.int64)
        known = np.zeros((self.shape[0] + 1, self.shape[1] + 1), dtype=np.int64)
        known[1:, 1:] = (cells != UNKNOWN).cumsum(axis=0).cumsum(axis=1)
        rows, cols = self._cells_of(xy)
        h = self.retire_half_cells
        r0, r1 = np.clip(rows - h, 0, self.shape[0]), np.clip(rows + h + 1, 0, self.shape[0])
        c0, c1 = np.clip(cols - h, 0, self.shape[1]), np.clip(cols + h + 1, 0, self.shape[1])
        return known[r1, c1] - known[r0, c1] - known[r1, c0] + known[r0, c0]

    def _remember(self, cells: np.ndarray, xy: np.ndarray) -> None:
        if self.retire_half_cells < 0 or len(xy) == 0:
            return
        self._retired_xy = np.concatenate([self._retired_xy, xy.reshape(-1, 2)])
        self._retired_known = np.concatenate([self._retired_known, self._known_in_areas(cells, xy)])

    def _reopen(self, cells: np.ndarray) -> None:
        """Forget the retired areas in which at least ``reopen_cells`` cells became known."""
        if len(self._retired_xy) == 0:
            return
        grown = self._known_in_areas(cells, self._retired_xy) - self._retired_known >= self.reopen_cells
        if grown.any():
            self.n_reopened += int(grown.sum())
            self._retired_xy, self._retired_known = self._retired_xy[~grown], self._retired_known[~grown]

    def _outside_retired(self, sites_m: np.ndarray) -> np.ndarray:
        """Whether each site lies outside every remembered retired area."""
        ok = np.ones(len(sites_m), dtype=bool)
        if len(self._retired_xy) == 0 or len(sites_m) == 0:
            return ok
        half_m = (self.retire_half_cells + 0.5) * self.resolution_m
        d = np.abs(sites_m[:, None, :] - self._retired_xy[None, :, :]).max(axis=2)
        return ~(d < half_m).any(axis=1)

    def retire(self, task_ids: Any, observed_cells: np.ndarray | OccupancyGrid) -> np.ndarray:
        """Remove the tasks ``task_ids`` (unknown ids are ignored) as ``retired`` and remember
        their areas (when :meth:`enable_retirement` was called); returns the ids removed."""
        cells = observed_cells.cells if isinstance(observed_cells, OccupancyGrid) else observed_cells
        gone = np.isin(self._ids, np.asarray(list(task_ids), dtype=np.int64))
        if not gone.any():
            return np.zeros(0, dtype=np.int64)
        self.removal_counts["retired"] += int(gone.sum())
        self._remember(cells, self._pos[gone])
        removed = self._ids[gone].copy()
        self._ids, self._pos = self._ids[~gone], self._pos[~gone]
        return removed

    def _initial_points(self, rng: np.random.Generator) -> np.ndarray:
        n = int(self.config.n_initial)
        if n == 0:
            return np.zeros((0, 2))
        from scipy.stats import qmc

        cls = qmc.Halton if self.config.sampler == "halton" else qmc.Sobol
        try:
            engine = cls(d=2, scramble=True, rng=rng)
        except TypeError:  # scipy < 1.15 calls the argument ``seed``
            engine = cls(d=2, scramble=True, seed=rng)
        if self.config.sampler == "sobol":
            # draw a whole power of two (Sobol's balance needs it) and keep the first n
            unit = engine.random_base2(int(np.ceil(np.log2(n))))[:n]
        else:
            unit = engine.random(n)
        w_m, h_m = self.size_m
        return np.column_stack([self.origin_m[0] + unit[:, 0] * w_m, self.origin_m[1] + unit[:, 1] * h_m])

    def add(self, points_m: np.ndarray) -> np.ndarray:
        """Add tasks at world points ``[N, 2]``; returns their new ids."""
        points = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(points)):
            raise InputError("task points_m must be finite (x_m, y_m) pairs")
        ids = np.arange(self._next_id, self._next_id + len(points), dtype=np.int64)
        self._next_id += len(points)
        self._ids = np.concatenate([self._ids, ids])
        self._pos = np.concatenate([self._pos, points])
        return ids

    # -- views ------------------------------------------------------------------------------
    @property
    def ids(self) -> np.ndarray:
        """Task ids ``[N]`` (int64, read-only view), in the order of :meth:`positions_m`."""
        v = self._ids.view()
        v.flags.writeable = False
        return v

    def positions_m(self) -> np.ndarray:
        """Task positions ``[N, 2]`` as world ``(x_m, y_m)`` (read-only view)."""
        v = self._pos.view()
        v.flags.writeable = False
        return v

    @property
    def tasks(self) -> tuple[Task, ...]:
        """The tasks as ``(task_id, x_m, y_m)`` tuples."""
        return tuple(Task(int(i), float(x), float(y)) for i, (x, y) in zip(self._ids, self._pos))

    def __len__(self) -> int:
        return len(self._ids)

    # -- update -----------------------------------------------------------------------------
    def _cells_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The cell of each world point, clipped to the map (a task on the far edge stays in)."""
        row, col = world_to_cell(xy[:, 0], xy[:, 1], self.origin_m, self.resolution_m)
        return np.clip(row, 0, self.shape[0] - 1), np.clip(col, 0, self.shape[1] - 1)

    def _centres_m(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        x, y = cell_to_world(rows, cols, self.origin_m, self.resolution_m)
        return np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])

    def _check_uncertainty(self, uncertainty: Any) -> np.ndarray | None:
        if uncertainty is None:
            return None
        unc = np.asarray(uncertainty, dtype=np.float64)
        if unc.shape != self.shape:
            raise InputError(f"uncertainty shape {unc.shape} differs from the task grid {self.shape}")
        if not np.all(np.isfinite(unc)):
            raise InputError("uncertainty must be finite (bits per cell); it holds NaN or inf")
        return unc

    def _propose(self, sites_m: np.ndarray, accepted: list[tuple[float, float]], robots: np.ndarray) -> int:
        """Append the proposals (in order) that keep the spacing and are off the robots."""
        cfg = self.config
        n0 = len(accepted)
        if len(sites_m) == 0:
            return 0
        # the distances to the tasks already there and to the robots in one go (the same
        # arithmetic as one norm per proposal, so the same proposals pass); only the ones
        # accepted in this loop are checked one by one
        ok = self._outside_retired(sites_m)
        before = np.concatenate([self._pos, np.array(accepted).reshape(-1, 2)])
        if len(before):
            ok &= np.linalg.norm(sites_m[:, None, :] - before[None], axis=2).min(axis=1) >= cfg.min_task_spacing_m
        if len(robots):
            ok &= np.linalg.norm(sites_m[:, None, :] - robots[None], axis=2).min(axis=1) > cfg.reach_radius_m
        new: list[np.ndarray] = []
        for p in sites_m[ok]:
            if new and np.min(np.linalg.norm(np.asarray(new) - p, axis=1)) < cfg.min_task_spacing_m:
                continue
            new.append(p)
        accepted.extend((float(p[0]), float(p[1])) for p in new)
        return len(accepted) - n0

    def _cover(self, rows: np.ndarray, cols: np.ndarray, accepted: list[tuple[float, float]],
               robots: np.ndarray) -> int:
        """Append covering tasks for the target cells ``rows, cols`` (see :func:`cover_sites`)."""
        if len(rows) == 0:
            return 0
        targets = self._centres_m(rows, cols)
        valid = self._outside_retired(targets)
        if len(robots):
            valid &= cKDTree(robots).query(targets)[0] > self.config.reach_radius_m
        tasks = np.concatenate([self._pos, np.array(accepted).reshape(-1, 2)])
        sites = cover_sites(targets, valid, tasks, float(self.config.cover_radius_m))
        accepted.extend((float(x), float(y)) for x, y in targets[sites])
        return len(sites)

    def update(
        self,
        observed_cells: np.ndarray | OccupancyGrid,
        robot_positions_m: np.ndarray,
        uncertainty: np.ndarray | None = None,
        *,
        extract_frontiers: bool = True,
        enclosed: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Remove finished tasks, then add frontier (and covering) tasks; returns
        ``(added_ids, removed_ids)``.

        ``extract_frontiers=False`` skips the (costlier) adding step, so the mission loop
        can check completion every step and add frontier tasks less often.
        ``uncertainty`` (float ``[H, W]``, bits per cell, e.g. the entropy behind the reward) is
        used only with ``config.uncertainty_tasks``; without it no uncertainty tasks are added.
        ``enclosed``: :func:`~genexplore.allocation.clusters.enclosed_unknown_mask` of
        ``observed_cells`` when the caller already has it (it is computed here otherwise).
        After an update that extracted frontiers, :attr:`frontier_sites` holds the frontier
        clusters it found, so the caller need not label the same map again.
        """
        cells = observed_cells.cells if isinstance(observed_cells, OccupancyGrid) else observed_cells
        _check_cells(cells, "observed_cells")
        if cells.shape != self.shape:
            raise InputError(f"observed_cells shape {cells.shape} differs from the task grid {self.shape}")
        unc = self._check_uncertainty(uncertainty)
        robots = np.asarray(robot_positions_m, dtype=np.float64).reshape(-1, 2)
        cfg = self.config
        res = self.resolution_m

        removed = np.zeros(0, dtype=np.int64)
        front = frontier_mask(cells)
        if enclosed is not None and np.shape(enclosed) != self.shape:
            raise InputError(f"enclosed mask shape {np.shape(enclosed)} differs from the task grid {self.shape}")
        self.frontier_sites = None
        if len(self._ids):
            rows, cols = self._cells_of(self._pos)
            state = cells[rows, cols]
            reason = np.full(len(self._ids), -1)
            if len(robots):
                d = np.linalg.norm(self._pos[:, None, :] - robots[None, :, :], axis=2).min(axis=1)
                reason[d <= cfg.reach_radius_m] = 0
            reason[(reason < 0) & (state == OCCUPIED)] = 1
            in_unknown = (reason < 0) & (state == UNKNOWN)
            if in_unknown.any():
                if enclosed is None:
                    enclosed = enclosed_unknown_mask(cells)
                reason[in_unknown & enclosed[rows, cols]] = 2
            known = (reason < 0) & (state != UNKNOWN)
            if known.any():
                if front.any():
                    # exact Euclidean distance (in cells) from each task cell to the nearest
                    # frontier cell; a k-d tree over the frontier cells is much cheaper than a
                    # distance transform of the whole map for a few dozen tasks
                    tree = cKDTree(np.argwhere(front))
                    dist_m = tree.query(np.column_stack([rows, cols]))[0] * res
                    reason[known & (dist_m > cfg.done_radius_m)] = 3
                else:
                    reason[known] = 3
            gone = reason >= 0
            for k, name in enumerate(REMOVAL_REASONS):
                self.removal_counts[name] += int(np.sum(reason == k))
            if self.remember_reached:
                self._remember(cells, self._pos[reason == 0])
            removed = self._ids[gone].copy()
            self._ids = self._ids[~gone]
            self._pos = self._pos[~gone]

        if not extract_frontiers:
            return np.zeros(0, dtype=np.int64), removed
        self._reopen(cells)
        accepted: list[tuple[float, float]] = []
        n_front = n_unc = 0
        if cfg.frontier:
            fc = label_clusters(front)
            proposals = largest_first(fc, cfg.min_frontier_cells)
            self.frontier_sites = proposals
            if proposals:
                r, c = np.array([(p[1], p[2]) for p in proposals]).T
                n_front += self._propose(self._centres_m(r, c), accepted, robots)
            if cfg.frontier_split:
                big = fc.sizes[fc.lab] >= cfg.min_frontier_cells
                n_front += self._cover(fc.rows[big], fc.cols[big], accepted, robots)
        if cfg.uncertainty_tasks and unc is not None:
            if enclosed is None:
                enclosed = enclosed_unknown_mask(cells)
            mask = uncertain_unknown_mask(cells, unc, cfg.uncertainty_threshold_bits, enclosed=enclosed)
            uc = label_clusters(mask)
            proposals_u = most_uncertain_first(uc, unc, cfg.min_uncertainty_cells)
            if proposals_u:
                r, c = np.array([(p[1], p[2]) for p in proposals_u]).T
                n_unc += self._propose(self._centres_m(r, c), accepted, robots)
            if cfg.uncertainty_split:
                big = uc.sizes[uc.lab] >= cfg.min_uncertainty_cells
                n_unc += self._cover(uc.rows[big], uc.cols[big], accepted, robots)
        added = np.zeros(0, dtype=np.int64)
        if accepted:
            added = self.add(np.array(accepted))
            self.n_frontier_added += n_front
            self.n_uncertainty_added += n_unc
        return added, removed
