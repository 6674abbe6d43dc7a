"""Floor-plan statistics: real floor plans (map files given as arguments) against generated ones.

Usage::

    python benchmarks/floorplan_stats.py PLAN.yaml [PLAN.yaml ...] [--n-generated 50] [--seed 0]

Prints one table: each given plan, the given plans pooled, and ``--n-generated`` plans of
:func:`genexplore.world.floorplan.floorplan_from_seed` (seeds ``(seed, i)``) pooled, with the
median and interquartile range (IQR = 25th-75th percentile) of each statistic.  Both kinds of
map are measured by the same code below, which knows nothing about how a plan was made:

* **door width** (m): gaps in walls.  The occupied cells are closed (morphological closing) with
  a 1 x L line along rows and, separately, along columns, L = ``MAX_DOOR_M``; each connected
  piece of newly filled cells is an opening of a wall, its extent along the line the door
  width.  Pieces thicker across the line than ``MAX_WALL_M`` are not doors but narrow free
  strips (the space between two nearby parallel walls), and pieces narrower than
  ``MIN_DOOR_M`` are drawing specks; both are dropped.
* **room area** (m^2): the free space with every door filled, split into 4-connected regions;
  regions touching the map edge (outside a building that is not walled all round), regions
  below ``MIN_ROOM_M2`` and regions narrower than ``MIN_ROOM_WIDTH_M`` (the inside of a
  hollow wall) are left out.
* **corridor width** (m): a region is a corridor when it is long and narrow: its width
  ``w = 2 * area / perimeter`` (exact for a long strip, also for a spine with branches; a
  square room reads half its side) lies in [``MIN_CORRIDOR_M``, ``MAX_CORRIDOR_M``] and its length
  ``area / w`` at least ``CORRIDOR_ASPECT`` times ``w``; one value per corridor region.
* **wall thickness** (m): along the skeleton of the occupied cells, the shorter of the
  horizontal and vertical occupied run through each skeleton cell (exact for axis-aligned
  walls; junctions and diagonal walls read thicker).
* **free fraction**: free cells over all cells of the map.

"Pooled" joins the values of all plans of a group (doors, rooms, corridors, skeleton cells),
so a large plan weighs more; the free fraction is pooled as one value per plan.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterable

import numpy as np

#: Widest wall gap counted as a door, and the closing line length (m).
MAX_DOOR_M = 2.0
#: Narrowest gap counted as a door (m); narrower gaps are drawing specks.
MIN_DOOR_M = 0.4
#: Thickest wall a door may pierce (m): a filled piece thicker than this is a free strip.
#: Some real plans draw thick walls hollow (two lines about 1.2 m apart), hence not 0.6.
MAX_WALL_M = 1.3
#: Smallest region counted as a room: its area (m^2) and its widest inscribed disc (m); a
#: narrower region is the inside of a hollow wall or the gap of a double wall.
MIN_ROOM_M2 = 1.0
MIN_ROOM_WIDTH_M = 1.0
#: Narrowest and widest corridor (m; narrower long regions are gaps between double walls), and
#: the least length / width ratio of a corridor region.
MIN_CORRIDOR_M = 1.0
MAX_CORRIDOR_M = 4.0
CORRIDOR_ASPECT = 5.0

STATS = ("free_fraction", "door_width_m", "wall_thickness_m", "room_area_m2", "corridor_width_m")


def door_fills(occ: np.ndarray, res_m: float) -> tuple[np.ndarray, list[float]]:
    """The cells that close the doors of ``occ`` (bool ``[H, W]``), and the door widths (m)."""
    from scipy import ndimage

    n = int(round(MAX_DOOR_M / res_m)) + 1
    max_thick = int(round(MAX_WALL_M / res_m))
    min_width = MIN_DOOR_M / res_m - 1e-9
    fill = np.zeros_like(occ)
    widths: list[float] = []
    for axis in (1, 0):  # along rows (doors in walls running along x), then along columns
        se = np.ones((1, n) if axis == 1 else (n, 1), dtype=bool)
        # pad with free cells so the closing does not treat the map edge as a wall
        closed = ndimage.binary_closing(np.pad(occ, n, constant_values=False), structure=se)[n:-n, n:-n]
        new = closed & ~occ
        lab, k = ndimage.label(new)
        for i, sl in enumerate(ndimage.find_objects(lab), start=1):
            along = sl[axis].stop - sl[axis].start
            across = sl[1 - axis].stop - sl[1 - axis].start
            if across > max_thick or along < min_width:
                continue
            fill[sl] |= lab[sl] == i
            widths.append(along * res_m)
    return fill, widths


def rooms(occ: np.ndarray, fill: np.ndarray) -> tuple[np.ndarray, int]:
    """4-connected free regions once the doors are filled, without edge-touching regions."""
    from scipy import ndimage

    lab, k = ndimage.label(~(occ | fill))
    edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    lab[np.isin(lab, edge[edge > 0])] = 0
    return lab, k


def room_and_corridor_stats(lab: np.ndarray, k: int, res_m: float) -> tuple[list[float], list[float]]:
    """Room areas (m^2) and corridor widths (m) of the labelled regions ``lab``."""
    from scipy import ndimage

    areas, corridors = [], []
    min_cells = MIN_ROOM_M2 / res_m**2
    for i, sl in enumerate(ndimage.find_objects(lab), start=1):
        if sl is None:
            continue
        mask = np.pad(lab[sl] == i, 1)
        cells = int(mask.sum())
        if cells < min_cells or 2.0 * ndimage.distance_transform_edt(mask).max() * res_m < MIN_ROOM_WIDTH_M:
            continue
        area = cells * res_m**2
        areas.append(area)
        edges = int(np.count_nonzero(mask[1:] != mask[:-1]) + np.count_nonzero(mask[:, 1:] != mask[:, :-1]))
        width = 2.0 * area / (edges * res_m)
        if MIN_CORRIDOR_M <= width <= MAX_CORRIDOR_M and area / width >= CORRIDOR_ASPECT * width:
            corridors.append(width)
    return areas, corridors


def wall_thickness(occ: np.ndarray, res_m: float) -> list[float]:
    """Per skeleton cell of the walls: the shorter occupied run (m) through it, rows or columns."""
    from skimage.morphology import skeletonize

    def runs(a: np.ndarray) -> np.ndarray:  # length of the run of True through each cell, per row
        out = np.zeros(a.shape, dtype=np.int32)
        for r in range(a.shape[0]):
            row = a[r]
            edges = np.flatnonzero(np.diff(np.concatenate([[0], row.view(np.int8), [0]])))
            for s, e in zip(edges[::2], edges[1::2]):
                out[r, s:e] = e - s
        return out

    skel = skeletonize(occ)
    t = np.minimum(runs(occ), runs(occ.T).T)
    return list(t[skel] * res_m)


def measure(cells: np.ndarray, res_m: float) -> dict[str, list[float]]:
    """Every statistic of one map (``cells`` in :mod:`genexplore.world.grid` states)."""
    from genexplore.world.grid import FREE, OCCUPIED

    occ = cells == OCCUPIED
    fill, widths = door_fills(occ, res_m)
    lab, k = rooms(occ, fill)
    areas, corridors = room_and_corridor_stats(lab, k, res_m)
    return {
        "free_fraction": [float((cells == FREE).mean())],
        "door_width_m": widths,
        "wall_thickness_m": wall_thickness(occ, res_m),
        "room_area_m2": areas,
        "corridor_width_m": corridors,
    }


def pool(rows: Iterable[dict[str, list[float]]]) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {s: [] for s in STATS}
    for row in rows:
        for s in STATS:
            out[s].extend(row[s])
    return out


def summary(values: list[float]) -> str:
    if not values:
        return "-"
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    fmt = "{:.3g}"
    return f"{fmt.format(med)} [{fmt.format(q1)}-{fmt.format(q3)}] n={len(values)}"


def print_table(named: list[tuple[str, dict[str, list[float]]]]) -> None:
    headers = ["map", *STATS]
    body = [[name, *(summary(stats[s]) for s in STATS)] for name, stats in named]
    widths = [max(len(r[i]) for r in [headers, *body]) for i in range(len(headers))]
    line = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    print(line(headers))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in body:
        print(line(r))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("maps", nargs="*", help="real floor plans (.yaml/.yml, .npz, .npy)")
    parser.add_argument("--n-generated", type=int, default=50, help="generated plans to measure (0: none)")
    parser.add_argument("--seed", type=int, default=0, help="base seed of the generated plans")
    args = parser.parse_args(argv)

    from genexplore.world.floorplan import floorplan_from_seed
    from genexplore.world.mapio import load_map

    named = []
    real = []
    for path in args.maps:
        grid = load_map(path)
        stats = measure(grid.cells, grid.resolution_m)
        real.append(stats)
        named.append((str(path).rsplit("/", 1)[-1], stats))
    if len(real) > 1:
        named.append(("given plans pooled", pool(real)))
    gen, times = [], []
    for i in range(args.n_generated):
        t0 = time.perf_counter()
        plan = floorplan_from_seed((args.seed, i))
        times.append(time.perf_counter() - t0)
        gen.append(measure(plan.grid.cells, plan.grid.resolution_m))
    if gen:
        named.append((f"generated x{len(gen)} pooled", pool(gen)))
    print_table(named)
    if times:
        print(f"\ngeneration time per plan: median {1000 * np.median(times):.0f} ms, "
              f"max {1000 * np.max(times):.0f} ms (wall, {len(times)} plans)")


if __name__ == "__main__":
    from genexplore.core.errors import InputError

    try:
        main()
    except (InputError, OSError) as exc:  # a bad or missing map file: one line naming it
        raise SystemExit(f"error: {exc}") from None
