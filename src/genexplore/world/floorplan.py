"""Procedural indoor floor plans: a walled building of corridors, rooms, halls and doors.

The towns of :mod:`genexplore.world.town` are open ground with solid buildings; real indoor
maps are the opposite, free space cut into rooms by thin walls and joined by doors.  This
generator draws such plans, at 0.1 m cells by default and at the size of real office
buildings (40-90 m x 20-70 m).

How a plan is made (lengths in metres, drawn uniformly from the config's ``(min, max)``
pairs; lengths are snapped to whole cells, walls and doors by drawing a whole number of cells
uniformly from the cell counts the range allows):

1. **Footprint.**  A ``width_m`` x ``height_m`` rectangle, walled all round by an outer wall
   of ``outer_wall_m`` on the map's edge (so every map edge cell is occupied, like the real
   plans robots start inside of: :func:`genexplore.world.starts.region_start_cells`).  The
   layout below is drawn along the footprint's longer side.
2. **End blocks.**  With probability ``end_block_prob`` at each end, a block one room deep
   (a ``room_depth_m``) spans the whole building across the end of the spine, as the rooms at
   the ends of an office corridor do.
3. **Spine.**  A corridor of ``corridor_width_m`` along the building, at a random offset, with
   a block of rooms on each side (on one side when the building is too narrow for two rows of
   rooms; no corridor when it is too narrow for one row and the corridor).
4. **Branches.**  On a side at least ``branch_min_depth_m`` deep, corridors run from the spine
   to the outer wall, one candidate every ``branch_spacing_m``, each kept with probability
   ``branch_prob``; they cut the side into blocks.  Junctions of corridors are open.
5. **Rooms.**  Each block becomes one open hall (probability ``hall_prob``), or rooms: along
   each side of the block that faces a corridor, a row of rooms ``room_depth_m`` deep and
   ``room_width_m`` wide each (both drawn log-uniformly, so small and large rooms are as
   common as in real plans), a closet of ``closet_depth_m`` cut off the back of a row room
   with probability ``closet_prob``; what is left of the block (its core) becomes a hall with
   probability ``core_hall_prob`` or is split recursively (a guillotine partition) into rooms
   whose sides are at least ``room_side_m`` min; a core room with a side longer than
   ``room_side_m`` max is always split, a smaller one again with probability
   ``split_more_prob``.  A block facing no corridor (an end block) is partitioned the same way.
   All interior walls are ``inner_wall_m`` thick.
6. **Doors.**  A door is an opening of ``door_width_m`` through the whole thickness of a wall
   between two free areas, at least ``door_jamb_m`` from the ends of their shared wall.  A
   room that shares a wall with a corridor gets a door to it with probability
   ``corridor_door_prob``, a hall one door per 12 m of every wall it shares with a corridor
   (at most 3).  Then, breadth first from the corridors, every room still cut off gets a door
   to a neighbour that is reached already, so the free space is one connected region (a
   plan without a corridor grows from its largest room).  A room whose shared walls are all
   too short for a door is filled solid, a shaft (not seen in thousands of plans: every room
   side fits a door, validated, and most rooms share a whole side with a neighbour).  Last,
   ``extra_door_prob`` of the remaining room to room walls get a door too (suites).
7. **Free fraction.**  A plan whose free fraction falls outside ``free_fraction`` is drawn
   again, from the same generator, up to ``max_attempts`` times.

**Labels: one per wall segment.**  :func:`genexplore.world.metrics.prediction_metrics` scores
"buildings": sets of occupied cells, counted *unseen* when none of their cells was observed and
*found* when more than half of them are predicted occupied.  A building's cells must therefore
be occupied cells; rooms are free space, and each interior wall bounds two rooms, so a room
label has no cells of its own to count.  The indoor analogue is a **wall segment**: a straight
piece of one wall between two junctions with other walls, a door or corridor opening, or the
wall's end (the outer wall is cut at its junctions the same way).  A segment is what a
predictor completes from a glimpse of its end, and a room with no observed wall has all its
segments unseen.  ``labels`` holds ids ``1..N`` on the occupied cells (0 on free cells); a
filled shaft is one segment.

Generation is deterministic for a given config and ``numpy.random.Generator`` state.
:data:`FLOORPLAN_VERSION` is saved with every map and must be bumped whenever the output for a
given seed changes.  The defaults are tuned so that door widths, wall thickness, room areas,
corridor widths and the free fraction are comparable with real floor plans
(``benchmarks/floorplan_stats.py`` measures both the same way).  Door widths default to
1.1-1.8 m, wider than a door leaf (0.8-0.9 m): the wall gaps real plans draw measure 1.4 m
(median; a doorway with its frame, double doors up to 1.8 m), and at 0.1 m cells a robot of
the mission's default 0.5 m radius passes only gaps of at least 11 cells (the planner blocks
every cell whose centre is closer than 5.5 cells to a wall cell's), so narrower doors would
shut the robots out of the rooms behind them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from genexplore.core.config import (
    check_int,
    check_interval,
    check_number,
    check_positive,
    check_range,
    seeded_generator,
    to_dict,
)
from genexplore.core.errors import InputError
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid, check_cell_count

FLOORPLAN_VERSION = "floorplan-v1"
#: Free-area kinds of :class:`Room`.
ROOM_KINDS = ("corridor", "room", "hall", "shaft")
#: A hall gets one door per this much wall shared with a corridor (m), at most
#: :data:`MAX_HALL_DOORS` per wall.
HALL_DOOR_SPACING_M = 12.0
MAX_HALL_DOORS = 3
#: Finest and coarsest cell accepted (m): finer than 1 cm a 90 m plan exceeds the cell limit,
#: coarser than 0.5 m a wall or door of realistic size is not a whole cell.
MIN_RESOLUTION_M = 0.01
MAX_RESOLUTION_M = 0.5

Range = tuple[float, float]



def _cell_range(name: str, value: Range, res: float, least: int) -> tuple[int, int]:
    """The whole cell counts ``[lo, hi]`` whose lengths lie in ``value`` (at least ``least``)."""
    lo = max(math.ceil(value[0] / res - 1e-6), least)
    hi = math.floor(value[1] / res + 1e-6)
    if hi < lo:
        raise InputError(
            f"{name} {tuple(value)} holds no whole number of at least {least} cell(s) of "
            f"resolution_m {res:g}"
        )
    return lo, hi


@dataclass(frozen=True)
class FloorPlanConfig:
    """Parameters of the floor-plan generator; ``(min, max)`` pairs are drawn per plan, per
    wall, per corridor or per door (see the module docstring for where each is used).

    ``width_m`` is the building's extent along x, ``height_m`` along y.  Walls
    (``outer_wall_m``, ``inner_wall_m``) are at least one cell thick, doors at least two cells
    wide, and every room side fits a door with its jambs (validated), so a door can always be
    placed.
    """

    width_m: Range = (40.0, 90.0)
    height_m: Range = (20.0, 70.0)
    resolution_m: float = 0.1
    outer_wall_m: Range = (0.3, 0.5)
    inner_wall_m: Range = (0.2, 0.4)
    door_width_m: Range = (1.1, 1.8)
    door_jamb_m: float = 0.2
    corridor_width_m: Range = (1.8, 4.0)
    room_width_m: Range = (2.5, 12.0)
    room_depth_m: Range = (5.0, 14.0)
    closet_prob: float = 0.2
    closet_depth_m: Range = (2.2, 3.5)
    room_side_m: Range = (2.5, 14.0)
    split_more_prob: float = 0.3
    hall_prob: float = 0.15
    core_hall_prob: float = 0.4
    end_block_prob: float = 0.4
    branch_min_depth_m: float = 12.0
    branch_spacing_m: Range = (10.0, 30.0)
    branch_prob: float = 0.7
    corridor_door_prob: float = 0.9
    extra_door_prob: float = 0.15
    free_fraction: Range = (0.8, 0.97)
    max_attempts: int = 20

    def __post_init__(self) -> None:
        res = check_number("resolution_m", self.resolution_m, low=MIN_RESOLUTION_M, high=MAX_RESOLUTION_M)
        ranges = ("width_m", "height_m", "outer_wall_m", "inner_wall_m", "door_width_m",
                  "corridor_width_m", "room_width_m", "room_depth_m", "closet_depth_m", "room_side_m",
                  "branch_spacing_m",
                  "free_fraction")
        for name in ranges:
            object.__setattr__(self, name, check_interval(name, getattr(self, name)))
        check_range("free_fraction max", self.free_fraction[1], 0.0, 1.0)
        check_positive("door_jamb_m", self.door_jamb_m, allow_zero=True)
        check_positive("branch_min_depth_m", self.branch_min_depth_m, allow_zero=True)
        for name in ("closet_prob", "split_more_prob", "hall_prob", "core_hall_prob", "end_block_prob", "branch_prob",
                     "corridor_door_prob", "extra_door_prob"):
            check_range(name, getattr(self, name), 0.0, 1.0)
        check_int("max_attempts", self.max_attempts, 1, 1000)
        # before anything is allocated: the largest plan the ranges allow must fit the limit
        rows, cols = math.ceil(self.height_m[1] / res), math.ceil(self.width_m[1] / res)
        check_cell_count(f"height_m x width_m max {self.height_m[1]:g} x {self.width_m[1]:g} m at "
                         f"resolution_m {res:g}: a grid", (rows, cols))
        _cell_range("outer_wall_m", self.outer_wall_m, res, 1)
        _cell_range("inner_wall_m", self.inner_wall_m, res, 1)
        door_lo, door_hi = _cell_range("door_width_m", self.door_width_m, res, 2)
        _cell_range("corridor_width_m", self.corridor_width_m, res, 2)
        if self.inner_wall_m[1] >= self.corridor_width_m[0]:
            raise InputError(f"inner_wall_m max {self.inner_wall_m[1]} must be below corridor_width_m "
                             f"min {self.corridor_width_m[0]}")
        if self.door_jamb_m < res - 1e-9:
            raise InputError(f"door_jamb_m {self.door_jamb_m} must be at least one cell "
                             f"(resolution_m {res:g}) so every door has wall on both sides")
        need = door_hi * res + 2 * self.door_jamb_m
        for name in ("room_width_m", "room_depth_m", "closet_depth_m", "room_side_m"):
            if getattr(self, name)[0] < need - 1e-9:
                raise InputError(
                    f"{name} min {getattr(self, name)[0]} must fit the widest door with its jambs "
                    f"(door_width_m max + 2 door_jamb_m = {need:g} m)"
                )
        smallest = 2 * self.outer_wall_m[1] + max(self.room_side_m[0], self.room_depth_m[0])
        for name in ("width_m", "height_m"):
            if getattr(self, name)[0] < smallest - 1e-9:
                raise InputError(
                    f"{name} min {getattr(self, name)[0]} must hold one room inside the outer "
                    f"wall (2 outer_wall_m max + room_side_m min = {smallest:g} m)"
                )


@dataclass(frozen=True)
class Room:
    """One free area of a plan (or a filled ``shaft``), as the cell box ``rows`` x ``cols``
    (half-open ``(start, stop)``); ``kind`` is one of :data:`ROOM_KINDS`."""

    kind: str
    rows: tuple[int, int]
    cols: tuple[int, int]

    @property
    def area_cells(self) -> int:
        return (self.rows[1] - self.rows[0]) * (self.cols[1] - self.cols[0])


@dataclass(frozen=True)
class Door:
    """One door: the cell box ``rows`` x ``cols`` opened through a wall; ``along`` is the axis
    (``"x"`` or ``"y"``) its width is measured on, ``width_m`` that width."""

    rows: tuple[int, int]
    cols: tuple[int, int]
    along: str
    width_m: float


@dataclass(frozen=True, eq=False)
class FloorPlan:
    """One generated floor plan: the ground-truth grid plus the layout it was drawn from.

    ``grid`` holds only free and occupied cells; ``labels`` (``int32``, same shape) holds the
    wall segment id ``1..N`` of each occupied cell and 0 on free cells (see the module
    docstring).  ``rooms`` are the free areas (corridors, rooms, halls) and filled shafts;
    ``doors`` the openings between them (junctions of corridors are open and not doors).
    ``attempts`` is how many plans were drawn until one had its free fraction in range.
    """

    grid: OccupancyGrid
    labels: np.ndarray
    rooms: tuple[Room, ...]
    doors: tuple[Door, ...]
    config: FloorPlanConfig = field(repr=False)
    attempts: int = 1
    version: str = FLOORPLAN_VERSION
    seed: int | tuple[int, ...] | None = None

    @property
    def n_wall_segments(self) -> int:
        return int(self.labels.max()) if self.labels.size else 0

    def count(self, kind: str) -> int:
        """How many rooms of ``kind`` (one of :data:`ROOM_KINDS`) the plan has."""
        return sum(r.kind == kind for r in self.rooms)

    @property
    def free_fraction(self) -> float:
        return float((self.grid.cells == FREE).mean())

    def metadata(self) -> dict:
        """A YAML/JSON-ready description: generator version, seed, config and summary."""
        seed = list(self.seed) if isinstance(self.seed, tuple) else self.seed
        h, w = self.grid.shape
        res = self.grid.resolution_m
        return {
            "generator": "genexplore.floorplan",  # a stored identifier of the family, not a module path
            "version": self.version,
            "seed": seed,
            "size_m": [round(w * res, 6), round(h * res, 6)],
            "n_rooms": self.count("room"),
            "n_halls": self.count("hall"),
            "n_corridors": self.count("corridor"),
            "n_shafts": self.count("shaft"),
            "n_doors": len(self.doors),
            "n_wall_segments": self.n_wall_segments,
            "free_fraction": round(self.free_fraction, 6),
            "attempts": self.attempts,
            "config": to_dict(self.config),
        }


# --------------------------------------------------------------------------------------------
# layout, in a local frame whose columns run along the building's longer side
# --------------------------------------------------------------------------------------------
class _Layout:
    """A guillotine partition of an ``h`` x ``w`` canvas into free boxes and wall bands."""

    def __init__(self, cfg: FloorPlanConfig, rng: np.random.Generator, h: int, w: int) -> None:
        self.cfg, self.rng, self.h, self.w = cfg, rng, h, w
        res = cfg.resolution_m
        self.res = res
        self.outer = _cell_range("outer_wall_m", cfg.outer_wall_m, res, 1)
        self.inner = _cell_range("inner_wall_m", cfg.inner_wall_m, res, 1)
        self.door = _cell_range("door_width_m", cfg.door_width_m, res, 2)
        self.corridor = _cell_range("corridor_width_m", cfg.corridor_width_m, res, 2)
        self.jamb = max(1, math.ceil(cfg.door_jamb_m / res - 1e-6))
        self.side_min = max(1, math.ceil(cfg.room_side_m[0] / res - 1e-6))
        self.side_max = max(self.side_min, math.floor(cfg.room_side_m[1] / res + 1e-6))
        self.depth_min = max(1, math.ceil(cfg.room_depth_m[0] / res - 1e-6))
        self.width_min = max(1, math.ceil(cfg.room_width_m[0] / res - 1e-6))
        self.closet_min = max(1, math.ceil(cfg.closet_depth_m[0] / res - 1e-6))
        self.occ = np.ones((h, w), dtype=bool)
        self.boxes: list[list[int]] = []  # free boxes [r0, r1, c0, c1]
        self.kinds: list[str] = []
        self.bands: list[tuple[int, int, int, int]] = []  # wall bands [r0, r1, c0, c1]
        self.doors: list[Door] = []

    # drawing helpers ------------------------------------------------------------------------
    def cells(self, r: Range) -> int:
        return max(1, round(float(self.rng.uniform(r[0], r[1])) / self.res))

    def log_cells(self, r: Range) -> int:
        """Cells of a length drawn log-uniformly from ``r`` (room sizes: as many small as large)."""
        return max(1, round(math.exp(float(self.rng.uniform(math.log(r[0]), math.log(r[1])))) / self.res))

    def whole(self, lohi: tuple[int, int]) -> int:
        return int(self.rng.integers(lohi[0], lohi[1] + 1))

    def split(self, box, across_rows: bool, pos: int, t: int):
        """Cut ``box`` by a wall band of ``t`` cells starting at row (or column) ``pos``."""
        r0, r1, c0, c1 = box
        if across_rows:
            self.bands.append((pos, pos + t, c0, c1))
            return (r0, pos, c0, c1), (pos + t, r1, c0, c1)
        self.bands.append((r0, r1, pos, pos + t))
        return (r0, r1, c0, pos), (r0, r1, pos + t, c1)

    def add(self, box, kind: str) -> None:
        r0, r1, c0, c1 = box
        self.occ[r0:r1, c0:c1] = False
        self.boxes.append([r0, r1, c0, c1])
        self.kinds.append(kind)

    # structure -----------------------------------------------------------------------------
    def build(self) -> None:
        h, w = self.h, self.w
        to = self.whole(self.outer)
        self.bands += [(0, to, 0, w), (h - to, h, 0, w), (to, h - to, 0, to), (to, h - to, w - to, w)]
        mid = (to, h - to, to, w - to)
        blocks = []  # (box, sides facing a corridor: a subset of "bt" + "lr")
        for end in (0, 1):  # end blocks across the spine's two ends
            if self.rng.random() < self.cfg.end_block_prob:
                depth, t = max(self.cells(self.cfg.room_depth_m), self.depth_min), self.whole(self.inner)
                if (mid[3] - mid[2]) - depth - t >= 3 * self.side_max:
                    if end == 0:
                        block, mid = self.split(mid, False, mid[2] + depth, t)
                    else:
                        mid, block = self.split(mid, False, mid[3] - depth - t, t)
                    blocks.append((block, ""))
        blocks += self.spine(mid)
        for block, facing in blocks:
            r0, r1, c0, c1 = block
            if self.rng.random() < self.cfg.hall_prob and min(r1 - r0, c1 - c0) >= 2 * self.side_min:
                self.add(block, "hall")
            else:
                self.rooms_of(block, facing)

    def spine(self, mid) -> list:
        """Lay the spine (and its branches) in ``mid``; return the blocks left for rooms."""
        r0, r1, c0, c1 = mid
        depth = r1 - r0
        cw = self.whole(self.corridor)
        t1, t2 = self.whole(self.inner), self.whole(self.inner)
        dmin = self.depth_min
        if depth >= cw + t1 + t2 + 2 * dmin:
            spare = depth - cw - t1 - t2 - 2 * dmin
            south = dmin + int(self.rng.integers(0, spare + 1))
            low, rest = self.split(mid, True, r0 + south, t1)
            corridor, high = self.split(rest, True, rest[0] + cw, t2)
            sides = [(low, "t"), (high, "b")]
        elif depth >= cw + t1 + dmin:
            if self.rng.random() < 0.5:  # corridor along the outer wall at the bottom
                corridor, high = self.split(mid, True, r0 + cw, t1)
                sides = [(high, "b")]
            else:
                low, corridor = self.split(mid, True, r1 - cw - t1, t1)
                sides = [(low, "t")]
        else:
            return [(mid, "")]
        self.add(corridor, "corridor")
        blocks = []
        for side, facing in sides:
            blocks += self.branches(side, facing)
        return blocks

    def branches(self, side, facing: str) -> list:
        """Cut a side block by corridors from the spine to the outer wall; return the blocks."""
        r0, r1, c0, c1 = side
        if (r1 - r0) * self.res < self.cfg.branch_min_depth_m:
            return [(side, facing)]
        blocks, cur, left = [], c0, ""
        x = c0 + self.cells(self.cfg.branch_spacing_m)
        while True:
            cw = self.whole(self.corridor)
            tl, tr = self.whole(self.inner), self.whole(self.inner)
            x = max(x, cur + self.side_min + tl)
            if x + cw + tr + self.side_min > c1:
                break
            if self.rng.random() < self.cfg.branch_prob:
                block, rest = self.split((r0, r1, cur, c1), False, x - tl, tl)
                corridor, _ = self.split(rest, False, x + cw, tr)
                blocks.append((block, facing + left + "r"))
                self.add(corridor, "corridor")
                cur, left = x + cw + tr, "l"
            x += cw + self.cells(self.cfg.branch_spacing_m)
        blocks.append(((r0, r1, cur, c1), facing + left))
        return blocks

    def rooms_of(self, box, facing: str) -> None:
        """Rows of rooms along the sides of ``box`` that face a corridor, then the core."""
        order = list(facing)
        self.rng.shuffle(order)
        for side in order:
            r0, r1, c0, c1 = box
            across = (r1 - r0) if side in "bt" else (c1 - c0)
            depth = max(self.log_cells(self.cfg.room_depth_m), self.depth_min)
            t = self.whole(self.inner)
            if across - depth - t < max(self.depth_min, self.side_min):  # the row fills the box
                self.row(box, side)
                return
            if side == "b":
                strip, box = self.split(box, True, r0 + depth, t)
            elif side == "t":
                box, strip = self.split(box, True, r1 - depth - t, t)
            elif side == "l":
                strip, box = self.split(box, False, c0 + depth, t)
            else:
                box, strip = self.split(box, False, c1 - depth - t, t)
            self.row(strip, side)
        if order and self.rng.random() < self.cfg.core_hall_prob:
            self.add(box, "hall")
        else:
            self.partition(box)

    def row(self, strip, side: str) -> None:
        """Cut a strip whose ``side`` faces a corridor into a row of rooms side by side."""
        r0, r1, c0, c1 = strip
        along_cols = side in "bt"
        start, stop = (c0, c1) if along_cols else (r0, r1)
        wmin = self.width_min
        while True:
            t = self.whole(self.inner)
            width = max(self.log_cells(self.cfg.room_width_m), wmin)
            if stop - start - width - t < wmin:
                break
            room, _ = self.split((r0, r1, start, stop) if along_cols else (start, stop, c0, c1),
                                 not along_cols, start + width, t)
            self.room(room, side)
            start += width + t
        self.room((r0, r1, start, stop) if along_cols else (start, stop, c0, c1), side)

    def room(self, box, side: str) -> None:
        """One room of a row; with ``closet_prob`` a closet is cut off its back."""
        if self.rng.random() < self.cfg.closet_prob:
            r0, r1, c0, c1 = box
            depth = max(self.cells(self.cfg.closet_depth_m), self.closet_min)
            t = self.whole(self.inner)
            if ((r1 - r0) if side in "bt" else (c1 - c0)) - depth - t >= self.depth_min:
                across_rows = side in "bt"
                if side in "bl":  # the corridor below / left: the closet at the far end
                    pos = (r1 if across_rows else c1) - depth - t
                else:
                    pos = (r0 if across_rows else c0) + depth
                for part in self.split(box, across_rows, pos, t):
                    self.add(part, "room")
                return
        self.add(box, "room")

    def partition(self, box) -> None:
        """Split ``box`` into rooms recursively (a guillotine partition, sides ``room_side_m``)."""
        stack = [box]
        smin, smax = self.side_min, self.side_max
        while stack:
            b = stack.pop()
            r0, r1, c0, c1 = b
            dh, dw = r1 - r0, c1 - c0
            t = self.whole(self.inner)
            can_rows, can_cols = dh >= 2 * smin + t, dw >= 2 * smin + t
            must = max(dh, dw) > smax
            if not (can_rows or can_cols) or (not must and self.rng.random() >= self.cfg.split_more_prob):
                self.add(b, "room")
                continue
            if can_rows and can_cols:
                across_rows = dh > dw if max(dh, dw) > 1.3 * min(dh, dw) else bool(self.rng.random() < 0.5)
            else:
                across_rows = can_rows
            lo_side = dh if across_rows else dw
            start = r0 if across_rows else c0
            pos = start + smin + int(self.rng.integers(0, lo_side - 2 * smin - t + 1))
            stack.extend(reversed(self.split(b, across_rows, pos, t)))

    # doors ---------------------------------------------------------------------------------
    def adjacency(self):
        """Pairs of free boxes separated by one wall: ``(i, j, across_rows, g0, g1, o0, o1)``
        with the wall's cells ``[g0, g1)`` across it and the shared stretch ``[o0, o1)``."""
        b = np.asarray(self.boxes, dtype=np.int64)
        tmax = self.inner[1]
        out = []
        for across_rows, (lo, hi, a, z) in ((True, (0, 1, 2, 3)), (False, (2, 3, 0, 1))):
            gap = b[None, :, lo] - b[:, None, hi]  # j starts after i ends
            ov0 = np.maximum(b[:, None, a], b[None, :, a])
            ov1 = np.minimum(b[:, None, z], b[None, :, z])
            ii, jj = np.nonzero((gap >= 1) & (gap <= tmax) & (ov1 > ov0))
            for i, j in zip(ii.tolist(), jj.tolist()):
                g0, g1, o0, o1 = int(b[i, hi]), int(b[j, lo]), int(ov0[i, j]), int(ov1[i, j])
                if not (self.occ[g0:g1, o0:o1] if across_rows else self.occ[o0:o1, g0:g1]).all():
                    continue  # not one wall between them (cannot happen in a guillotine partition)
                out.append((i, j, across_rows, int(b[i, hi]), int(b[j, lo]), int(ov0[i, j]), int(ov1[i, j])))
        return out

    def open_door(self, edge, k: int = 1) -> bool:
        """Open ``k`` doors (spread along the shared stretch) through the wall of ``edge``."""
        _, _, across_rows, g0, g1, o0, o1 = edge
        opened = False
        for part in range(k):  # each door in its own part, a jamb from the part's ends
            p0 = o0 + (o1 - o0) * part // k + self.jamb
            p1 = o0 + (o1 - o0) * (part + 1) // k - self.jamb
            width = self.whole(self.door)
            if p1 - p0 < width:
                width = p1 - p0
                if width < self.door[0]:
                    continue
            p = p0 + int(self.rng.integers(0, p1 - p0 - width + 1))
            if across_rows:
                rows, cols, along = (g0, g1), (p, p + width), "x"
            else:
                rows, cols, along = (p, p + width), (g0, g1), "y"
            self.occ[rows[0]:rows[1], cols[0]:cols[1]] = False
            self.doors.append(Door(rows, cols, along, round(width * self.res, 9)))
            opened = True
        return opened

    def connect(self) -> None:
        n = len(self.boxes)
        edges = self.adjacency()
        need = self.door[0] + 2 * self.jamb
        fits = [e[6] - e[5] >= need for e in edges]
        nbrs: list[list[int]] = [[] for _ in range(n)]
        for k, (i, j, *_rest) in enumerate(edges):
            nbrs[i].append(k)
            nbrs[j].append(k)
        corridor = [kind == "corridor" for kind in self.kinds]
        joined = list(corridor)
        doored = [False] * len(edges)
        for k, (i, j, across_rows, g0, g1, o0, o1) in enumerate(edges):  # corridor junctions: open
            if corridor[i] and corridor[j]:
                if across_rows:
                    self.occ[g0:g1, o0:o1] = False
                else:
                    self.occ[o0:o1, g0:g1] = False
                doored[k] = True
        for i in range(n):  # rooms and halls onto the corridors beside them
            if corridor[i]:
                continue
            onto = [k for k in nbrs[i] if fits[k] and corridor[edges[k][0] + edges[k][1] - i]]
            if not onto:
                continue
            if self.kinds[i] == "hall":
                for k in onto:
                    e = edges[k]
                    count = min(MAX_HALL_DOORS, 1 + int((e[6] - e[5]) * self.res // HALL_DOOR_SPACING_M))
                    doored[k] = self.open_door(e, count) or doored[k]
                    joined[i] = joined[i] or doored[k]
            elif self.rng.random() < self.cfg.corridor_door_prob:
                k = max(onto, key=lambda m: edges[m][6] - edges[m][5])
                doored[k] = joined[i] = self.open_door(edges[k])
        if not any(joined) and n:  # no corridor: grow from the largest room
            joined[max(range(n), key=lambda m: (self.boxes[m][1] - self.boxes[m][0])
                       * (self.boxes[m][3] - self.boxes[m][2]))] = True
        queue = [i for i in range(n) if joined[i]]
        while queue:  # breadth first: a door from every room still cut off to a reached one
            v = queue.pop(0)
            order = self.rng.permutation(len(nbrs[v])) if nbrs[v] else []
            for m in order:
                k = nbrs[v][int(m)]
                u = edges[k][0] + edges[k][1] - v
                if joined[u] or not fits[k]:
                    continue
                if self.open_door(edges[k]):
                    doored[k] = joined[u] = True
                    queue.append(u)
        for i in range(n):  # no door fits: fill it
            if not joined[i]:
                r0, r1, c0, c1 = self.boxes[i]
                self.occ[r0:r1, c0:c1] = True
                self.kinds[i] = "shaft"
        for k, e in enumerate(edges):  # suites: a few more doors between rooms
            i, j = e[0], e[1]
            if doored[k] or not fits[k] or "shaft" in (self.kinds[i], self.kinds[j]):
                continue
            if self.rng.random() < self.cfg.extra_door_prob:
                doored[k] = self.open_door(e)

    # labels --------------------------------------------------------------------------------
    def labels(self) -> np.ndarray:
        """Wall segment ids: each band cut at its openings and where another band meets it."""
        labels = np.zeros((self.h, self.w), dtype=np.int32)
        bands = np.asarray(self.bands, dtype=np.int64)
        horizontal = (bands[:, 3] - bands[:, 2]) >= (bands[:, 1] - bands[:, 0])
        next_id = 0
        for k, (r0, r1, c0, c1) in enumerate(bands.tolist()):
            if horizontal[k]:
                wall = self.occ[r0:r1, c0:c1].all(axis=0)
                o = bands[~horizontal]  # vertical bands touching this one from below or above
                meet = (o[:, 2] >= c0) & (o[:, 3] <= c1) & ((o[:, 1] == r0) | (o[:, 0] == r1))
                centres = (o[meet, 2] + o[meet, 3]) // 2 - c0
                thick = r1 - r0
            else:
                wall = self.occ[r0:r1, c0:c1].all(axis=1)
                o = bands[horizontal]
                meet = (o[:, 0] >= r0) & (o[:, 1] <= r1) & ((o[:, 3] == c0) | (o[:, 2] == c1))
                centres = (o[meet, 0] + o[meet, 1]) // 2 - r0
                thick = c1 - c0
            n = wall.size
            new = wall.copy()
            new[1:] &= ~wall[:-1]  # the start of every run of wall
            cuts = centres[(centres >= thick) & (centres < n - thick)]
            new[cuts] |= wall[cuts]
            ids = np.cumsum(new) + next_id
            next_id = int(ids[-1]) if n else next_id
            seg = np.where(wall, ids, 0).astype(np.int32)
            if horizontal[k]:
                labels[r0:r1, c0:c1] = np.where(self.occ[r0:r1, c0:c1], seg[None, :], 0)
            else:
                labels[r0:r1, c0:c1] = np.where(self.occ[r0:r1, c0:c1], seg[:, None], 0)
        for box, kind in zip(self.boxes, self.kinds):
            if kind == "shaft":
                next_id += 1
                r0, r1, c0, c1 = box
                labels[r0:r1, c0:c1] = next_id
        # renumber 1..N in order of first appearance per band (drops ids of fully open runs)
        used = np.zeros(next_id + 1, dtype=bool)
        used[labels.ravel()] = True
        used[0] = False
        remap = np.zeros(next_id + 1, dtype=np.int32)
        remap[used] = np.arange(1, int(used.sum()) + 1, dtype=np.int32)
        return remap[labels]


def _draw_size(rng: np.random.Generator, r: Range, res: float) -> int:
    lo, hi = math.ceil(r[0] / res - 1e-6), math.floor(r[1] / res + 1e-6)
    return int(min(max(round(float(rng.uniform(r[0], r[1])) / res), lo), max(hi, lo)))


def generate_floorplan(
    config: FloorPlanConfig,
    rng: np.random.Generator,
    *,
    seed: int | tuple[int, ...] | None = None,
) -> FloorPlan:
    """Generate one floor plan from ``config``, drawing only from ``rng``.

    ``seed`` is not used for drawing; it is recorded in :meth:`FloorPlan.metadata` so a saved
    map says how to regenerate it (see :func:`floorplan_from_seed`).  Raises
    :class:`InputError` when ``max_attempts`` plans in a row miss ``free_fraction``.
    """
    if not isinstance(config, FloorPlanConfig):
        raise InputError(f"config must be a FloorPlanConfig, got {type(config).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    cfg = config
    res = cfg.resolution_m
    lo, hi = cfg.free_fraction
    fractions = []
    for attempt in range(1, cfg.max_attempts + 1):
        rows = _draw_size(rng, cfg.height_m, res)
        cols = _draw_size(rng, cfg.width_m, res)
        flip = rows > cols  # lay the spine along the longer side
        lay = _Layout(cfg, rng, *((cols, rows) if flip else (rows, cols)))
        lay.build()
        lay.connect()
        frac = 1.0 - float(lay.occ.mean())
        fractions.append(frac)
        if lo <= frac <= hi:
            break
    else:
        raise InputError(
            f"no floor plan with free_fraction in [{lo:g}, {hi:g}] in max_attempts={cfg.max_attempts} "
            f"draws (free fractions {min(fractions):.3f}-{max(fractions):.3f}); widen free_fraction "
            f"or change the wall and room sizes"
        )
    occ, labels = lay.occ, lay.labels()
    rooms = [Room(kind, (b[0], b[1]), (b[2], b[3])) for b, kind in zip(lay.boxes, lay.kinds)]
    doors = lay.doors
    if flip:
        occ, labels = occ.T, labels.T
        rooms = [Room(r.kind, r.cols, r.rows) for r in rooms]
        doors = [Door(d.cols, d.rows, "y" if d.along == "x" else "x", d.width_m) for d in doors]
    cells = np.where(occ, OCCUPIED, FREE).astype(np.uint8)
    return FloorPlan(
        grid=OccupancyGrid(np.ascontiguousarray(cells), res, (0.0, 0.0)),
        labels=np.ascontiguousarray(labels),
        rooms=tuple(rooms),
        doors=tuple(doors),
        config=cfg,
        attempts=attempt,
        version=FLOORPLAN_VERSION,
        seed=seed,
    )


def floorplan_from_seed(seed: int | tuple[int, ...], config: FloorPlanConfig | None = None) -> FloorPlan:
    """Generate the floor plan for ``seed`` (an int, or a tuple such as ``(base_seed, index)``).

    The generator is ``numpy.random.default_rng(numpy.random.SeedSequence(seed))``; the seed is
    recorded in the plan's metadata.
    """
    seed, rng = seeded_generator(seed)
    return generate_floorplan(config if config is not None else FloorPlanConfig(), rng, seed=seed)
