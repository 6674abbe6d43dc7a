"""Exploration tasks: quasirandom points over the whole map plus frontier tasks.

The paper ("Problem Definition and Approach") scatters quasirandom task points over the
entire bounded area at the start, so the allocator can weigh regions and route robots over a
long horizon, and lets a frontier extractor add tasks where space is left uncovered.  The
rules it leaves open are fixed here (tested in ``tests/test_tasks.py``):

* **Initial tasks**: ``n_initial`` points of a scrambled Halton or Sobol sequence
  (``scipy.stats.qmc``, scrambled with the given ``numpy.random.Generator``) in the map's
  rectangle.
* **Frontier tasks**: frontier cells are known-free cells 4-adjacent to an unknown cell.
  They are grouped into 8-connected clusters (``scipy.ndimage.label``); each cluster of at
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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from genexplore.config import check_bool, check_choice, check_positive
from genexplore.errors import InputError
from genexplore.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, _check_cells

SAMPLERS = ("halton", "sobol")
REMOVAL_REASONS = ("reached", "occupied", "enclosed", "observed")
_CROSS = ndimage.generate_binary_structure(2, 1)
_SQUARE = ndimage.generate_binary_structure(2, 2)


class Task(NamedTuple):
    task_id: int
    x_m: float
    y_m: float


@dataclass(frozen=True)
class TaskConfig:
    """Task generation and completion parameters (see the module docstring)."""

    n_initial: int = 40
    sampler: str = "halton"
    frontier: bool = True
    min_frontier_cells: int = 8
    min_task_spacing_m: float = 5.0
    reach_radius_m: float = 1.5
    done_radius_m: float = 5.0

    def __post_init__(self) -> None:
        for name in ("n_initial", "min_frontier_cells"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise InputError(f"{name} must be an integer >= 0, got {value!r}")
        if self.min_frontier_cells < 1:
            raise InputError(f"min_frontier_cells must be >= 1, got {self.min_frontier_cells!r}")
        check_choice("sampler", self.sampler, SAMPLERS)
        check_bool("frontier", self.frontier)
        check_positive("min_task_spacing_m", self.min_task_spacing_m, allow_zero=True)
        check_positive("reach_radius_m", self.reach_radius_m)
        check_positive("done_radius_m", self.done_radius_m, allow_zero=True)


def frontier_mask(cells: np.ndarray) -> np.ndarray:
    """Known-free cells 4-adjacent to an unknown cell."""
    unknown = cells == UNKNOWN
    return (cells == FREE) & ndimage.binary_dilation(unknown, _CROSS)


def frontier_clusters(cells: np.ndarray, min_cells: int, *,
                      front: np.ndarray | None = None) -> list[tuple[int, int, int]]:
    """8-connected frontier clusters of at least ``min_cells`` cells, largest first.

    Each is ``(size, row, col)``: its size and the cluster cell nearest to its centroid.
    ``front`` is :func:`frontier_mask` of ``cells`` when the caller already has it.
    """
    if front is None:
        front = frontier_mask(cells)
    labels, n = ndimage.label(front, _SQUARE)
    if n == 0:
        return []
    rows, cols = np.nonzero(front)
    lab = labels[rows, cols]
    sizes = np.bincount(lab, minlength=n + 1)
    mean_r = np.bincount(lab, weights=rows, minlength=n + 1) / np.maximum(sizes, 1)
    mean_c = np.bincount(lab, weights=cols, minlength=n + 1) / np.maximum(sizes, 1)
    d2 = (rows - mean_r[lab]) ** 2 + (cols - mean_c[lab]) ** 2
    order = np.lexsort((d2, lab))  # by label, then distance to the centroid
    first = order[np.r_[True, lab[order][1:] != lab[order][:-1]]]
    out = [(int(sizes[lab[i]]), int(rows[i]), int(cols[i])) for i in first if sizes[lab[i]] >= min_cells]
    out.sort(key=lambda t: (-t[0], t[1], t[2]))
    return out


def enclosed_unknown_mask(cells: np.ndarray) -> np.ndarray:
    """Unknown cells in 4-connected unknown regions touching neither the map edge nor free cells."""
    unknown = cells == UNKNOWN
    labels, n = ndimage.label(unknown, _CROSS)
    if n == 0:
        return np.zeros(cells.shape, dtype=bool)
    open_labels = np.zeros(n + 1, dtype=bool)
    near_free = ndimage.binary_dilation(cells == FREE, _CROSS) & unknown
    open_labels[np.unique(labels[near_free])] = True
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    open_labels[np.unique(edge)] = True
    open_labels[0] = True  # label 0 is "not unknown"
    return ~open_labels[labels]


class TaskPool:
    """The current task set; :meth:`update` adds frontier tasks and removes finished ones."""

    def __init__(self, grid_frame: OccupancyGrid, config: TaskConfig | None, rng: np.random.Generator):
        if not isinstance(grid_frame, OccupancyGrid):
            raise InputError(f"grid_frame must be an OccupancyGrid, got {type(grid_frame).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise InputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.config = config if config is not None else TaskConfig()
        self.shape = grid_frame.shape
        self.resolution_m = grid_frame.resolution_m
        self.origin_m = grid_frame.origin_m
        self._next_id = 0
        self._ids = np.zeros(0, dtype=np.int64)
        self._pos = np.zeros((0, 2), dtype=np.float64)
        self.removal_counts = {reason: 0 for reason in REMOVAL_REASONS}
        self.n_frontier_added = 0
        self.add(self._initial_points(rng))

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
        w_m, h_m = self.shape[1] * self.resolution_m, self.shape[0] * self.resolution_m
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
        col = np.floor((xy[:, 0] - self.origin_m[0]) / self.resolution_m).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin_m[1]) / self.resolution_m).astype(np.int64)
        return np.clip(row, 0, self.shape[0] - 1), np.clip(col, 0, self.shape[1] - 1)

    def update(
        self,
        observed_cells: np.ndarray | OccupancyGrid,
        robot_positions_m: np.ndarray,
        *,
        extract_frontiers: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Remove finished tasks, then add frontier tasks; returns ``(added_ids, removed_ids)``.

        ``extract_frontiers=False`` skips the (costlier) frontier step, so the mission loop
        can check completion every step and add frontier tasks less often.
        """
        cells = observed_cells.cells if isinstance(observed_cells, OccupancyGrid) else observed_cells
        _check_cells(cells, "observed_cells")
        if cells.shape != self.shape:
            raise InputError(f"observed_cells shape {cells.shape} differs from the task grid {self.shape}")
        robots = np.asarray(robot_positions_m, dtype=np.float64).reshape(-1, 2)
        cfg = self.config
        res = self.resolution_m

        removed = np.zeros(0, dtype=np.int64)
        front = frontier_mask(cells)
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
                enclosed = enclosed_unknown_mask(cells)[rows, cols]
                reason[in_unknown & enclosed] = 2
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
            removed = self._ids[gone].copy()
            self._ids = self._ids[~gone]
            self._pos = self._pos[~gone]

        added = np.zeros(0, dtype=np.int64)
        if cfg.frontier and extract_frontiers:
            accepted: list[tuple[float, float]] = []
            for _, r, c in frontier_clusters(cells, cfg.min_frontier_cells, front=front):
                p = np.array([self.origin_m[0] + (c + 0.5) * res, self.origin_m[1] + (r + 0.5) * res])
                near = np.concatenate([self._pos, np.array(accepted).reshape(-1, 2)])
                if len(near) and np.min(np.linalg.norm(near - p, axis=1)) < cfg.min_task_spacing_m:
                    continue
                if len(robots) and np.min(np.linalg.norm(robots - p, axis=1)) <= cfg.reach_radius_m:
                    continue
                accepted.append((float(p[0]), float(p[1])))
            if accepted:
                added = self.add(np.array(accepted))
                self.n_frontier_added += len(added)
        return added, removed
