"""Grid path planning on the known map, and geodesic travel times for the task allocator.

Rules (tested in ``tests/test_planner.py``):

* **What blocks.**  Known occupied cells, grown by the robot radius, block; unknown cells are
  treated as free (optimistic planning: the mission re-plans when a newly seen obstacle cuts a
  path: the mission tests each remaining path against the footprints of the obstacles seen
  since the last check with :func:`polyline_hits`, the one segment-against-grid test).  A cell is
  blocked when the distance between
  its centre and the centre of the nearest occupied cell is below
  ``robot_radius_m + resolution_m / 2`` (the robot, standing on a cell centre, overlaps the
  occupied cell's square).  Occupied cells are always grown by at least their 8 neighbours:
  no robot fits through the shared corner of two diagonally touching cells, and without that
  an 8-connected search would slip through a diagonal wall.
* **Search.**  8-connected Dijkstra on unit costs (a diagonal step costs sqrt 2; a numba
  bucket-queue kernel, :func:`dijkstra`), so path lengths are Euclidean lengths of grid paths;
  the distances are those of ``skimage.graph.MCP_Geometric`` on a 1 / inf cost map.
* **Start and goal snapping.**  A robot can find itself on a blocked cell (a wall came into
  view next to it); its start is moved to the nearest unblocked cell.  A goal on a blocked
  cell is moved to the nearest unblocked cell if that lies within ``goal_tolerance_m``
  (tasks are reached within a radius, so a task hugging a wall is still reachable); otherwise
  the goal is unreachable.  Points outside the grid are unreachable.
* **Travel time** is ``max(geodesic length, straight-line distance) / speed``: the geodesic
  runs between cell centres, and taking the maximum keeps it no shorter than the straight
  line between the exact points.  Unreachable goals get ``inf``.  On a map finer than
  ``travel_cell_m`` the geodesic is searched on cells of about that size (a 0.1 m map's
  travel times cost what a 0.5 m map's do; see :meth:`GridPlanner.travel_time_s`).
* **Straight first** (:class:`StraightFirstPlanner`, the learning environment's planner): the
  straight segment to the goal when no blocked cell lies on it, else the grid search.
* **Caching.**  One full Dijkstra from a start cell gives the cost to every cell and the
  predecessor of every cell at once; both are cached per start cell until the blocked cells
  change, so :meth:`GridPlanner.plan` from a robot whose travel times were just computed
  only traces the predecessors back; a plan from a start with no cached search stops its search
  once the goal is settled (the same path, a smaller search).  The blocked map is grown incrementally: known cells
  never change state in a mission, so an update that adds occupied cells stamps only their
  footprints, and an update that blocks no new cell (only free cells seen, or obstacles
  inside already blocked zones) keeps the cached searches.  ``map_version`` counts updates,
  ``blocked_version`` the changes of the blocked map.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np
from numba import njit

from genexplore.core.config import check_positive
from genexplore.core.errors import InputError
from genexplore.world.grid import OCCUPIED, OccupancyGrid, _check_cells, cell_to_world, world_to_cell

_CACHE_SIZE = 32
_SQRT2 = math.sqrt(2.0)


def inflation_offsets(robot_radius_m: float, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) offsets of the cells one occupied cell blocks (the rule in the module docstring).

    A cell is blocked when its centre is closer than ``robot_radius_m / resolution_m + 0.5``
    cells to the occupied cell's centre, and the 8 neighbours always are: the offsets with
    ``dr**2 + dc**2 < max(limit, 1.5)**2`` (the 8 neighbours lie at most sqrt 2 < 1.5 away).
    """
    limit = max(robot_radius_m / resolution_m + 0.5, 1.5)
    k = int(math.ceil(limit))
    dr, dc = np.mgrid[-k : k + 1, -k : k + 1]
    keep = dr**2 + dc**2 < limit**2
    return dr[keep].astype(np.int64), dc[keep].astype(np.int64)


# --------------------------------------------------------------------------------------------
# numba kernels
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def stamp_offsets(mask, rows, cols, off_r, off_c):  # fmt: skip
    """Set ``mask`` true at every ``(rows[i] + off_r[k], cols[i] + off_c[k])`` on the grid."""
    n_rows, n_cols = mask.shape
    for i in range(rows.size):
        for k in range(off_r.size):
            r = rows[i] + off_r[k]
            c = cols[i] + off_c[k]
            if 0 <= r < n_rows and 0 <= c < n_cols:
                mask[r, c] = True


@njit(cache=True)
def dijkstra(closed_padded, n_cols_padded, start, buckets, goal=-1):  # fmt: skip
    """8-connected Dijkstra from the flat cell ``start`` of a padded grid.

    With ``goal >= 0`` the search stops once that cell is settled: every settled cell (the goal
    and each cell of its predecessor chain among them) then has the distance and predecessor
    the full search gives it, since the full search settles cells in the same order; the cells
    not yet settled are left inf / -1.

    ``closed_padded`` (bool, flat) is true on blocked cells and on a one-cell border around the
    grid, so the inner loop needs no bounds checks; it is copied, not changed.  ``buckets``
    (int32 ``[3, >= 8 * cells + 1]``) is scratch space, reused between calls.  Returns ``dist``
    (float64, flat padded, in cells; inf where unreachable) and ``pred`` (int32, flat padded
    index of each reached cell's predecessor; -1 at the start and where unreached).

    Steps cost 1 or sqrt 2, so a bucket queue with buckets one cell wide is exact (Dial's
    algorithm): a cell's tentative distance cannot be lowered by a cell of its own bucket, so
    each bucket is settled in any order, and a step reaches at most two buckets ahead, so
    three circular buckets suffice.  A cell is pushed at most once per neighbour.
    """
    n = closed_padded.size
    wp = n_cols_padded
    closed = closed_padded.copy()  # blocked, the border, or settled
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, dtype=np.int32)
    offs = np.array([-wp - 1, -wp, -wp + 1, -1, 1, wp - 1, wp, wp + 1])
    cost = np.array([_SQRT2, 1.0, _SQRT2, 1.0, 1.0, _SQRT2, 1.0, _SQRT2])
    counts = np.zeros(3, dtype=np.int64)
    dist[start] = 0.0
    buckets[0, 0] = start
    counts[0] = 1
    k = 0
    empty = 0
    while empty < 3:
        slot = k % 3
        m = counts[slot]
        k += 1
        if m == 0:
            empty += 1
            continue
        empty = 0
        for i in range(m):
            u = buckets[slot, i]
            if closed[u]:
                continue  # a stale entry of a cell settled earlier
            closed[u] = True
            if u == goal:
                return _unsettled_to_inf(dist, pred, closed, closed_padded)
            d = dist[u]
            for j in range(8):
                v = u + offs[j]
                if closed[v]:
                    continue
                nd = d + cost[j]
                if nd < dist[v]:
                    dist[v] = nd
                    pred[v] = u
                    s = int(nd) % 3
                    buckets[s, counts[s]] = v
                    counts[s] += 1
        counts[slot] = 0
    return dist, pred


@njit(cache=True)
def _unsettled_to_inf(dist, pred, closed, closed_padded):  # fmt: skip
    """After an early stop: forget the tentative values of the cells not settled."""
    for v in range(dist.size):
        if not closed[v] or closed_padded[v]:
            dist[v] = np.inf
            pred[v] = -1
    return dist, pred


@njit(cache=True)
def segment_hits(mask, ax, ay, bx, by, origin_x, origin_y, resolution_m, skip_r, skip_c, outside_hits):  # fmt: skip
    """True when a point sampled on the segment a -> b lies on a true cell of ``mask``.

    The segment is sampled every quarter cell, end points included.  Samples in cell
    ``(skip_r, skip_c)`` are ignored (pass -1 to skip none); a sample off the grid counts as
    a hit when ``outside_hits``.
    """
    n_rows, n_cols = mask.shape
    dx = bx - ax
    dy = by - ay
    n = max(2, int(math.ceil(math.hypot(dx, dy) / (0.25 * resolution_m))) + 1)
    for i in range(n):
        t = i / (n - 1)
        r = int(math.floor((ay + t * dy - origin_y) / resolution_m))
        c = int(math.floor((ax + t * dx - origin_x) / resolution_m))
        if r == skip_r and c == skip_c:
            continue
        if r < 0 or r >= n_rows or c < 0 or c >= n_cols:
            if outside_hits:
                return True
            continue
        if mask[r, c]:
            return True
    return False


@njit(cache=True)
def polyline_hits(mask, way_xy, origin_x, origin_y, resolution_m, skip_first_cell, outside_hits):  # fmt: skip
    """True when a point sampled along the polyline ``way_xy [P, 2]`` lies on a true cell of ``mask``.

    Each segment is sampled as in :func:`segment_hits`.  With ``skip_first_cell``, samples in
    the cell of the first point are ignored (a robot's own cell never blocks it).
    """
    skip_r = -1
    skip_c = -1
    if skip_first_cell:
        skip_r = int(math.floor((way_xy[0, 1] - origin_y) / resolution_m))
        skip_c = int(math.floor((way_xy[0, 0] - origin_x) / resolution_m))
    for s in range(way_xy.shape[0] - 1):
        if segment_hits(mask, way_xy[s, 0], way_xy[s, 1], way_xy[s + 1, 0], way_xy[s + 1, 1],
                        origin_x, origin_y, resolution_m, skip_r, skip_c, outside_hits):
            return True
    return False


@njit(cache=True)
def _nearest_unblocked(blocked, rows, cols, max_d2):  # fmt: skip
    """Per query cell: the nearest unblocked cell within ``sqrt(max_d2)`` cells, by rings.

    Returns (row, col, squared distance); the distance is inf where there is none.
    """
    n_rows, n_cols = blocked.shape
    reach = max(n_rows, n_cols)
    out_r = rows.copy()
    out_c = cols.copy()
    out_d2 = np.zeros(rows.size)
    for i in range(rows.size):
        r0 = rows[i]
        c0 = cols[i]
        if not blocked[r0, c0]:
            continue
        best = np.inf
        k = 1
        while k <= reach and k * k <= max_d2 and k * k < best:  # ring k lies >= k cells away
            for dr in range(-k, k + 1):
                step = 1 if (dr == -k or dr == k) else 2 * k
                for dc in range(-k, k + 1, step):
                    r = r0 + dr
                    c = c0 + dc
                    if r < 0 or r >= n_rows or c < 0 or c >= n_cols or blocked[r, c]:
                        continue
                    d2 = float(dr * dr + dc * dc)
                    if d2 < best and d2 <= max_d2:
                        best = d2
                        out_r[i] = r
                        out_c[i] = c
            k += 1
        out_d2[i] = best
    return out_r, out_c, out_d2


@njit(cache=True)
def _trace(pred, goal, n_cols_padded):  # fmt: skip
    """(row, col) cells ``[P, 2]`` (unpadded) from the search's start to the flat padded cell ``goal``."""
    n = 1
    v = goal
    while pred[v] >= 0:
        v = pred[v]
        n += 1
    out = np.empty((n, 2), dtype=np.int64)
    v = goal
    for i in range(n - 1, -1, -1):
        out[i, 0] = v // n_cols_padded - 1
        out[i, 1] = v % n_cols_padded - 1
        v = pred[v]
    return out


# --------------------------------------------------------------------------------------------
# the planner
# --------------------------------------------------------------------------------------------
class GridPlanner:
    """Plans on the latest observed map; call :meth:`update` whenever the map changes."""

    def __init__(
        self,
        resolution_m: float,
        *,
        robot_radius_m: float = 0.5,
        origin_m: tuple[float, float] = (0.0, 0.0),
        goal_tolerance_m: float = 1.0,
        travel_cell_m: float | None = None,
    ):
        check_positive("resolution_m", resolution_m)
        check_positive("robot_radius_m", robot_radius_m, allow_zero=True)
        check_positive("goal_tolerance_m", goal_tolerance_m, allow_zero=True)
        if travel_cell_m is not None:
            check_positive("travel_cell_m", travel_cell_m)
        #: cells of the travel-time search per map cell along each axis (1: the map's own cells)
        self.travel_factor = 1 if travel_cell_m is None else max(1, int(round(travel_cell_m / resolution_m)))
        self._coarse: dict | None = None  # the travel-time search grid, rebuilt when blocked changes
        self.resolution_m = float(resolution_m)
        self.robot_radius_m = float(robot_radius_m)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.origin_m = (float(origin_m[0]), float(origin_m[1]))
        self.offsets = inflation_offsets(self.robot_radius_m, self.resolution_m)
        self._occupied: np.ndarray | None = None
        self._blocked: np.ndarray | None = None
        self._closed_padded: np.ndarray | None = None  # flat, blocked cells plus a border
        self._buckets: np.ndarray | None = None  # the search's scratch space
        self._cache: OrderedDict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = OrderedDict()
        self.map_version = 0
        self.blocked_version = 0

    # -- map --------------------------------------------------------------------------------
    def update(self, observed_cells: np.ndarray | OccupancyGrid) -> None:
        """Take a new observed map (``uint8`` CellState array or ``OccupancyGrid``).

        When the new map keeps every occupied cell of the previous one, only the footprints
        of the new occupied cells are stamped; if no cell becomes blocked the cached searches
        stay valid.  Any other change rebuilds the blocked map.
        """
        if isinstance(observed_cells, OccupancyGrid):
            if observed_cells.resolution_m != self.resolution_m or observed_cells.origin_m != self.origin_m:
                raise InputError(
                    f"observed grid frame (resolution_m={observed_cells.resolution_m}, "
                    f"origin_m={observed_cells.origin_m}) differs from the planner's "
                    f"(resolution_m={self.resolution_m}, origin_m={self.origin_m})"
                )
            observed_cells = observed_cells.cells
        _check_cells(observed_cells, "observed_cells")
        occupied = observed_cells == OCCUPIED
        old = self._occupied
        if old is not None and old.shape == occupied.shape and not (old & ~occupied).any():
            fresh = occupied & ~old
            blocked = self._blocked.copy()
        else:
            fresh = occupied
            blocked = np.zeros(occupied.shape, dtype=bool)
        rows, cols = np.nonzero(fresh)
        stamp_offsets(blocked, rows.astype(np.int64), cols.astype(np.int64), *self.offsets)
        blocked.flags.writeable = False
        if self._blocked is None or not np.array_equal(blocked, self._blocked):
            self._blocked = blocked
            self._closed_padded = np.pad(blocked, 1, constant_values=True).ravel()
            if self._buckets is None or self._buckets.shape[1] < 8 * self._closed_padded.size + 1:
                self._buckets = np.empty((3, 8 * self._closed_padded.size + 1), dtype=np.int32)
            self._cache.clear()
            self._coarse = None
            self.blocked_version += 1
        self._occupied = occupied
        self.map_version += 1

    def _require_map(self) -> np.ndarray:
        if self._blocked is None:
            raise InputError("GridPlanner has no map yet: call update(observed_cells) first")
        return self._blocked

    @property
    def blocked(self) -> np.ndarray:
        """Boolean ``[H, W]``: cells the robot centre may not enter (inflated obstacles)."""
        return self._require_map()

    # -- coordinates ------------------------------------------------------------------------
    def _to_cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World points ``[N, 2]`` to (row, col, inside) integer cell indices."""
        shape = self._require_map().shape
        row, col = world_to_cell(xy[:, 0], xy[:, 1], self.origin_m, self.resolution_m)
        inside = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
        return np.where(inside, row, 0), np.where(inside, col, 0), inside

    def _to_world(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        x, y = cell_to_world(rows, cols, self.origin_m, self.resolution_m)
        return np.stack([x, y], axis=-1).astype(np.float64)

    def _snap(self, xy: np.ndarray, tolerance_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cells of ``xy`` moved off blocked cells; ``ok`` is False where that is impossible."""
        rows, cols, inside = self._to_cells(xy)
        max_d2 = (tolerance_m / self.resolution_m) ** 2 if math.isfinite(tolerance_m) else np.inf
        near_r, near_c, d2 = _nearest_unblocked(self.blocked, rows, cols, float(max_d2) * (1 + 1e-12))
        ok = inside & np.isfinite(d2) & (np.sqrt(d2) * self.resolution_m <= tolerance_m)
        return near_r, near_c, ok

    @staticmethod
    def _as_points(name: str, xy) -> np.ndarray:
        arr = np.asarray(xy, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None]
        if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
            raise InputError(f"{name} must be finite (x_m, y_m) points of shape [N, 2], got shape {np.shape(xy)}")
        return arr

    def _search(self, cell: tuple[int, int], goal: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(cost map ``[H, W]`` in metres, padded predecessors) of the Dijkstra from ``cell``, cached.

        With a ``goal`` cell and no cached search from ``cell``, the search stops once the goal
        is settled (:func:`dijkstra`) and is not cached: the goal's distance and path are those
        of the full search, the cells farther away are left unreached."""
        cached = self._cache.get(cell)
        if cached is None:
            n_rows, n_cols = self.blocked.shape
            start = (cell[0] + 1) * (n_cols + 2) + cell[1] + 1
            stop = -1 if goal is None else (goal[0] + 1) * (n_cols + 2) + goal[1] + 1
            dist, pred = dijkstra(self._closed_padded, n_cols + 2, start, self._buckets, stop)
            dist *= self.resolution_m
            cost = dist.reshape(n_rows + 2, n_cols + 2)[1:-1, 1:-1]
            cost.flags.writeable = False
            if goal is not None:
                return cost, pred
            cached = (cost, pred)
            self._cache[cell] = cached
            if len(self._cache) > _CACHE_SIZE:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(cell)
        return cached

    # -- planning ---------------------------------------------------------------------------
    def plan(self, start_xy, goal_xy) -> np.ndarray | None:
        """Shortest path as world waypoints ``[P, 2]`` (start first), or None if unreachable.

        Waypoints: the exact start, the centre of the start cell (of the cell it was snapped
        to), the centres of the cells where the grid path turns, the centre of the goal cell,
        and the exact goal when it lies in that cell.  Consecutive waypoints are joined by
        straight 8-connected runs of grid cells (:func:`polyline_hits` checks them).
        """
        start = self._as_points("start_xy", start_xy)[:1]
        goal = self._as_points("goal_xy", goal_xy)[:1]
        sr, sc, s_ok = self._snap(start, np.inf)
        gr, gc, g_ok = self._snap(goal, self.goal_tolerance_m)
        if not (s_ok[0] and g_ok[0]):
            return None
        s_cell, g_cell = (int(sr[0]), int(sc[0])), (int(gr[0]), int(gc[0]))
        dist, pred = self._search(s_cell, goal=g_cell)
        if not np.isfinite(dist[g_cell]):
            return None
        n_cols_padded = dist.shape[1] + 2
        cells = _trace(pred, (g_cell[0] + 1) * n_cols_padded + g_cell[1] + 1, n_cols_padded)
        step = np.diff(cells, axis=0)
        turns = np.flatnonzero(np.any(step[1:] != step[:-1], axis=1)) + 1
        keep = np.concatenate([[0], turns, [len(cells) - 1]]) if len(cells) > 1 else np.array([0])
        waypoints = [start, self._to_world(cells[keep, 0], cells[keep, 1])]
        raw_r, raw_c, _ = self._to_cells(goal)
        if (int(raw_r[0]), int(raw_c[0])) == g_cell:
            waypoints.append(goal)
        path = np.vstack(waypoints)
        same = np.concatenate([[False], np.all(np.diff(path, axis=0) == 0, axis=1)])
        return path[~same]

    # -- allocator cost ---------------------------------------------------------------------
    def cost_map_m(self, start_xy) -> np.ndarray:
        """Geodesic distance (m) from the start's cell to every cell centre; inf if unreachable."""
        start = self._as_points("start_xy", start_xy)[:1]
        sr, sc, ok = self._snap(start, np.inf)
        if not ok[0]:
            return np.full(self._require_map().shape, np.inf)
        return self._search((int(sr[0]), int(sc[0])))[0]
    def _coarse_cost_m(self, cell: tuple[int, int]) -> np.ndarray:
        """Geodesic distance (m) on the travel grid from the travel cell holding map ``cell``.

        A travel cell (``travel_factor`` x ``travel_factor`` map cells) is blocked only when all
        its map cells are, so a door the robot fits through stays open; a wall still closes
        the travel grid where its blocked band (the wall grown by the robot's radius on both
        sides) is at least two travel cells wide, since such a band holds a whole row or
        column of travel cells (a 0.5 m robot and 0.5 m travel cells: a band of >= 1.1 m).
        Searches are cached per travel cell until the blocked map changes."""
        f = self.travel_factor
        if self._coarse is None:
            blocked = self.blocked
            h, w = blocked.shape
            hc, wc = -(-h // f), -(-w // f)
            padded = np.ones((hc * f, wc * f), dtype=bool)
            padded[:h, :w] = blocked
            coarse = padded.reshape(hc, f, wc, f).all(axis=(1, 3))
            closed = np.pad(coarse, 1, constant_values=True).ravel()
            self._coarse = {"shape": (hc, wc), "closed": closed, "cache": OrderedDict(),
                            "buckets": np.empty((3, 8 * closed.size + 1), dtype=np.int32)}
        c = self._coarse
        key = (cell[0] // f, cell[1] // f)
        cost = c["cache"].get(key)
        if cost is None:
            hc, wc = c["shape"]
            start = (key[0] + 1) * (wc + 2) + key[1] + 1
            dist, _ = dijkstra(c["closed"], wc + 2, start, c["buckets"])
            cost = dist.reshape(hc + 2, wc + 2)[1:-1, 1:-1] * (f * self.resolution_m)
            c["cache"][key] = cost
            if len(c["cache"]) > _CACHE_SIZE:
                c["cache"].popitem(last=False)
        return cost

    def travel_time_s(self, start_xy, goals_xy, speed_mps: float) -> np.ndarray:
        """Expected travel time (s) from ``start_xy`` to each goal of ``goals_xy [N, 2]``.

        With ``travel_factor`` > 1 (``travel_cell_m`` larger than the map's cells) the geodesic
        is taken on the coarser travel grid (:meth:`_coarse_cost_m`) between the travel cells of
        the snapped start and goals: an estimate for the allocator, within about a travel
        cell per turn of the exact one, at a small part of the cost on a fine map.  Paths
        (:meth:`plan`) are always planned on the map's own cells."""
        check_positive("speed_mps", speed_mps)
        start = self._as_points("start_xy", start_xy)[0]
        goals = self._as_points("goals_xy", goals_xy) if len(np.asarray(goals_xy)) else np.zeros((0, 2))
        gr, gc, ok = self._snap(goals, self.goal_tolerance_m)
        if self.travel_factor > 1:
            sr, sc, s_ok = self._snap(start[None], np.inf)
            if s_ok[0]:
                f = self.travel_factor
                cost = self._coarse_cost_m((int(sr[0]), int(sc[0])))
                geodesic = np.where(ok, cost[gr // f, gc // f], np.inf)
            else:
                geodesic = np.full(len(goals), np.inf)
        else:
            cost = self.cost_map_m(start)
            geodesic = np.where(ok, cost[gr, gc], np.inf)
        straight = np.linalg.norm(goals - start, axis=1)
        return np.maximum(geodesic, straight) / float(speed_mps)


class StraightFirstPlanner(GridPlanner):
    """A :class:`GridPlanner` that takes the straight line when it is clear.

    The straight segment start -> goal is the shortest path when no blocked cell (inflated
    known obstacle) lies on it (:func:`segment_hits`, the robot's own cell aside, as for the
    grid search's start; a point off the map blocks); only otherwise is the grid search run.
    The check costs microseconds, the search milliseconds on a 200 x 200 map, so a learned
    policy's nearby waypoints are cheap.  The path is ``[start, goal]`` with the exact goal (no
    snapping), so a goal on a blocked cell always goes to the grid search."""

    def plan(self, start_xy, goal_xy) -> np.ndarray | None:
        start = self._as_points("start_xy", start_xy)[0]
        goal = self._as_points("goal_xy", goal_xy)[0]
        x, y, gx, gy = float(start[0]), float(start[1]), float(goal[0]), float(goal[1])
        ox, oy = self.origin_m
        res = self.resolution_m
        skip_r, skip_c = math.floor((y - oy) / res), math.floor((x - ox) / res)
        if not segment_hits(self.blocked, x, y, gx, gy, ox, oy, res, skip_r, skip_c, True):
            return np.array([[x, y], [gx, gy]])
        return super().plan(start_xy, goal_xy)
