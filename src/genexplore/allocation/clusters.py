"""Cluster kernels of the task pool: where on the team map tasks could go.

What :class:`genexplore.allocation.tasks.TaskPool` asks of the map, computed here on cell
arrays (no tasks, no configs), so the kernels can be tested and timed by themselves:

* :func:`frontier_mask`: known-free cells 4-adjacent to an unknown cell.
* :func:`label_clusters`: the 8-connected clusters of a mask, with the size of each and its
  cell nearest to its centroid (the first such cell in row-major order on ties).  The labels
  are those of ``scipy.ndimage.label(mask, generate_binary_structure(2, 2))`` (numbered in
  raster order of each cluster's first cell), computed by a numba flood fill that visits only
  the cells of the mask, since a mask is a thin set of cells on a large map; the
  centroid-nearest cells are found in one pass rather than by sorting.
  :func:`frontier_clusters` and :func:`uncertainty_clusters` order them (largest first; most
  total uncertainty first; ties by row and column, so the order is deterministic).
* :func:`enclosed_unknown_mask`: unknown cells in 4-connected unknown regions that touch
  neither the map edge nor a free cell (the inside of a building whose walls have been
  seen), found as the unknown cells a flood fill from the open unknown cells does not reach,
  which gives the same cells as labelling every unknown region.
* :func:`uncertain_unknown_mask`: unknown, non-enclosed cells above an uncertainty threshold.
* :func:`cover_sites`: greedy covering: take the uncovered target nearest to an existing task
  and put a task at the target within the radius of it that lies farthest from every task,
  until every valid target lies within the radius of a task; a new task is never within the
  radius of another.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from genexplore.world.grid import FREE, UNKNOWN, dilate_cross


def frontier_mask(cells: np.ndarray) -> np.ndarray:
    """Known-free cells 4-adjacent to an unknown cell."""
    unknown = cells == UNKNOWN
    return (cells == FREE) & dilate_cross(unknown)


class Clusters(NamedTuple):
    """8-connected clusters of a mask: its cells, their labels and per-cluster statistics."""

    rows: np.ndarray  # [n] cells of the mask
    cols: np.ndarray
    lab: np.ndarray  # [n] cluster label (1..k) of each cell
    sizes: np.ndarray  # [k + 1] cells per label
    site: np.ndarray  # [k'] index (into rows/cols) of the centroid-nearest cell of each label


@njit(cache=True)
def _label8(mask):  # fmt: skip
    """8-connected labels of ``mask`` (int32, 1..n, numbered in raster order of each cluster's
    first cell, as ``scipy.ndimage.label`` numbers them with the 3 x 3 structure) and n, by a
    flood fill that visits only the cells of the mask."""
    h, w = mask.shape
    labels = np.zeros((h, w), dtype=np.int32)
    queue = np.empty(h * w, dtype=np.int64)
    n = 0
    for r0 in range(h):
        for c0 in range(w):
            if not mask[r0, c0] or labels[r0, c0] != 0:
                continue
            n += 1
            labels[r0, c0] = n
            queue[0] = r0 * w + c0
            head = 0
            tail = 1
            while head < tail:
                v = queue[head]
                head += 1
                r = v // w
                c = v % w
                for dr in range(-1, 2):
                    rr = r + dr
                    if rr < 0 or rr >= h:
                        continue
                    for dc in range(-1, 2):
                        cc = c + dc
                        if cc < 0 or cc >= w:
                            continue
                        if mask[rr, cc] and labels[rr, cc] == 0:
                            labels[rr, cc] = n
                            queue[tail] = rr * w + cc
                            tail += 1
    return labels, n


def label_clusters(mask: np.ndarray) -> Clusters:
    """The 8-connected clusters of ``mask``: its cells in row-major order, their labels, the
    size of each label and each cluster's cell nearest to its centroid."""
    labels, n = _label8(np.ascontiguousarray(mask, dtype=bool))
    rows, cols = np.nonzero(mask)
    lab = labels[rows, cols]
    sizes = np.bincount(lab, minlength=n + 1)
    if n == 0:
        return Clusters(rows, cols, lab, sizes, np.zeros(0, dtype=np.int64))
    mean_r = np.bincount(lab, weights=rows, minlength=n + 1) / np.maximum(sizes, 1)
    mean_c = np.bincount(lab, weights=cols, minlength=n + 1) / np.maximum(sizes, 1)
    d2 = (rows - mean_r[lab]) ** 2 + (cols - mean_c[lab]) ** 2
    return Clusters(rows, cols, lab, sizes, _nearest_per_label(lab, d2, n + 1))


@njit(cache=True)
def _nearest_per_label(lab, d2, n_labels):  # fmt: skip
    """Per label present (in label order): the index of its smallest ``d2``, the first such
    index on ties, i.e. the first index of each label in ``np.lexsort((d2, lab))`` (a stable
    sort), without sorting."""
    best = np.full(n_labels, -1, dtype=np.int64)
    for i in range(lab.size):
        k = lab[i]
        if best[k] < 0 or d2[i] < d2[best[k]]:
            best[k] = i
    out = np.empty(n_labels, dtype=np.int64)
    m = 0
    for k in range(n_labels):
        if best[k] >= 0:
            out[m] = best[k]
            m += 1
    return out[:m]


def frontier_clusters(cells: np.ndarray, min_cells: int, *,
                      front: np.ndarray | None = None) -> list[tuple[int, int, int]]:
    """8-connected frontier clusters of at least ``min_cells`` cells, largest first.

    Each is ``(size, row, col)``: its size and the cluster cell nearest to its centroid.
    ``front`` is :func:`frontier_mask` of ``cells`` when the caller already has it.
    """
    if front is None:
        front = frontier_mask(cells)
    return largest_first(label_clusters(front), min_cells)


def largest_first(cl: Clusters, min_cells: int) -> list[tuple[int, int, int]]:
    """``(size, row, col)`` of each cluster of at least ``min_cells`` cells, largest first."""
    out = [(int(cl.sizes[cl.lab[i]]), int(cl.rows[i]), int(cl.cols[i]))
           for i in cl.site if cl.sizes[cl.lab[i]] >= min_cells]
    out.sort(key=lambda t: (-t[0], t[1], t[2]))
    return out


def uncertain_unknown_mask(cells: np.ndarray, uncertainty: np.ndarray, threshold_bits: float, *,
                           enclosed: np.ndarray | None = None) -> np.ndarray:
    """Unknown, non-enclosed cells whose uncertainty is above ``threshold_bits``.

    Enclosed cells (:func:`enclosed_unknown_mask`) are left out: no robot can reach or observe
    them, so a task there would only be removed again.
    """
    if enclosed is None:
        enclosed = enclosed_unknown_mask(cells)
    return (cells == UNKNOWN) & (uncertainty > threshold_bits) & ~enclosed


def uncertainty_clusters(mask: np.ndarray, uncertainty: np.ndarray,
                         min_cells: int) -> list[tuple[float, int, int]]:
    """8-connected clusters of ``mask`` of at least ``min_cells`` cells, most uncertain first.

    Each is ``(total_bits, row, col)``: the cluster's summed uncertainty and its cell nearest
    to its centroid.  Ties keep the order of (row, col), so the result is deterministic.
    """
    return most_uncertain_first(label_clusters(mask), uncertainty, min_cells)


def most_uncertain_first(cl: Clusters, uncertainty: np.ndarray, min_cells: int) -> list[tuple[float, int, int]]:
    """``(total_bits, row, col)`` of each cluster of at least ``min_cells`` cells, most total
    ``uncertainty`` first."""
    if len(cl.site) == 0:
        return []
    mass = np.bincount(cl.lab, weights=uncertainty[cl.rows, cl.cols], minlength=len(cl.sizes))
    out = [(float(mass[cl.lab[i]]), int(cl.rows[i]), int(cl.cols[i]))
           for i in cl.site if cl.sizes[cl.lab[i]] >= min_cells]
    out.sort(key=lambda t: (-t[0], t[1], t[2]))
    return out


def enclosed_unknown_mask(cells: np.ndarray) -> np.ndarray:
    """Unknown cells in 4-connected unknown regions touching neither the map edge nor free cells.

    Computed as the unknown cells a 4-connected flood fill through unknown cells does not
    reach from the unknown cells on the edge or next to a free cell (the same cells as
    labelling the unknown regions and keeping the closed ones, at the cost of the open ones)."""
    return _enclosed_unknown(np.ascontiguousarray(cells))


@njit(cache=True)
def _enclosed_unknown(cells):  # fmt: skip
    h, w = cells.shape
    reached = np.zeros((h, w), dtype=np.bool_)
    qr = np.empty(h * w, dtype=np.int32)
    qc = np.empty(h * w, dtype=np.int32)
    n = 0
    for r in range(h):
        for c in range(w):
            if cells[r, c] != 0:
                continue
            if (r == 0 or r == h - 1 or c == 0 or c == w - 1 or cells[r - 1, c] == 1 or cells[r + 1, c] == 1
                    or cells[r, c - 1] == 1 or cells[r, c + 1] == 1):
                reached[r, c] = True
                qr[n] = r
                qc[n] = c
                n += 1
    i = 0
    while i < n:
        r = qr[i]
        c = qc[i]
        i += 1
        if r > 0 and cells[r - 1, c] == 0 and not reached[r - 1, c]:
            reached[r - 1, c] = True
            qr[n] = r - 1
            qc[n] = c
            n += 1
        if r < h - 1 and cells[r + 1, c] == 0 and not reached[r + 1, c]:
            reached[r + 1, c] = True
            qr[n] = r + 1
            qc[n] = c
            n += 1
        if c > 0 and cells[r, c - 1] == 0 and not reached[r, c - 1]:
            reached[r, c - 1] = True
            qr[n] = r
            qc[n] = c - 1
            n += 1
        if c < w - 1 and cells[r, c + 1] == 0 and not reached[r, c + 1]:
            reached[r, c + 1] = True
            qr[n] = r
            qc[n] = c + 1
            n += 1
    out = np.zeros((h, w), dtype=np.bool_)
    for r in range(h):
        for c in range(w):
            out[r, c] = cells[r, c] == 0 and not reached[r, c]
    return out


def cover_sites(targets_m: np.ndarray, valid: np.ndarray, tasks_m: np.ndarray,
                radius_m: float) -> np.ndarray:
    """Greedy covering: indices of ``targets_m`` at which to add tasks (in order).

    After adding them every target with ``valid`` true lies within ``radius_m`` of a task
    (``tasks_m`` or an added one); sites are chosen among the valid targets.  Each step takes
    the uncovered valid target nearest to a task and puts the new task at the valid target
    within ``radius_m`` of it that lies farthest from every task, so a new task is always more
    than ``radius_m`` from every other one.  Each step costs O(targets) in numpy; the number
    of steps is the number of tasks added.
    """
    targets = np.asarray(targets_m, dtype=np.float64).reshape(-1, 2)
    valid = np.asarray(valid, dtype=bool)
    tasks = np.asarray(tasks_m, dtype=np.float64).reshape(-1, 2)
    if len(targets) == 0 or not valid.any():
        return np.zeros(0, dtype=np.int64)
    near = cKDTree(tasks).query(targets)[0] if len(tasks) else np.full(len(targets), np.inf)
    tree = cKDTree(targets)
    sites: list[int] = []
    while True:
        open_ = np.flatnonzero(valid & (near > radius_m))
        if len(open_) == 0:
            break
        u = open_[np.argmin(near[open_])]  # first of the nearest: deterministic
        cand = np.sort(np.asarray(tree.query_ball_point(targets[u], radius_m), dtype=np.int64))
        cand = cand[valid[cand]]  # holds u itself
        s = int(cand[np.argmax(near[cand])])
        sites.append(s)
        near = np.minimum(near, np.hypot(targets[:, 0] - targets[s, 0], targets[:, 1] - targets[s, 1]))
    return np.asarray(sites, dtype=np.int64)
