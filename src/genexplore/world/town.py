"""Procedural town maps: a curved main street with buildings along both sides.

The paper's generator ("Training Set" section): "a main street with random orientation and
curvature, then ... a random number of buildings to place along the street.  Buildings are
drawn from a small set of parameterized types (rectangular, L-shaped, and C-shaped) with
randomized shape parameters, and placed on both sides of the street with some randomness in
the relative spacing and angular orientation."  Its motivating scene is "a small town next to
an adjacent open field", so some towns leave part of the street without buildings.

How a town is made (all lengths in metres, world frame of :mod:`genexplore.world.grid`, origin at
the lower-left map corner):

1. **Street.**  A line at a random angle through a point near the map centre, bent sideways by
   a smooth sine offset of random amplitude, phase and frequency (a gentle arc or S-curve),
   buffered to a random street width.  It always crosses the whole map.
2. **Open field.**  With probability ``open_field_prob`` buildings are only placed along a
   contiguous part of the street, one end of it left free as an open field.
3. **Buildings.**  Walking along each side of the street with random spacing, each candidate
   building gets a random type and shape parameters, a random setback from the street edge,
   and the orientation of the street's local tangent plus a small random angle.  A candidate
   is kept if it lies inside the map (``edge_margin_m`` from the edge, so robots can start on
   the edge), keeps ``setback_m[0]`` from the street and ``min_gap_m`` from every kept
   building (so lidar can pass between them).  If more candidates fit than the drawn number
   of buildings, a random subset is kept; in small maps fewer may fit.
4. **Raster.**  Buildings are solid polygons rasterised onto the grid: a cell is occupied when
   its centre lies inside.  Wings are at least two cells thick (validated), which keeps every
   rasterised building one solid, 4-connected region without diagonal-only contacts that a
   lidar ray could slip through, at any angle (the tests check this at 45 degrees; with
   one-cell wings about two thirds of the buildings would leak).  Everything else is free;
   ``labels`` holds building ids ``1..N`` (0 = no building).

Generation is deterministic for a given config and ``numpy.random.Generator`` state.
:data:`TOWN_VERSION` is saved with every map and must be bumped whenever the output for a
given seed changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import LineString, Polygon, box
from shapely.geometry.base import BaseGeometry

from genexplore.core.config import (
    check_choice,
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
from genexplore.world.mapio import MAX_RESOLUTION_M, MIN_RESOLUTION_M

TOWN_VERSION = "town-v1"
BUILDING_TYPES = ("rect", "L", "C")
#: Smallest opening between the arms of an L or C building, in metres.
MIN_COURTYARD_M = 2.0
#: Most buildings a town may ask for (far more than fit in any map MAX_CELLS allows).
MAX_BUILDINGS = 100_000

Range = tuple[float, float]



@dataclass(frozen=True)
class TownConfig:
    """Parameters of the town generator; ``(min, max)`` pairs are drawn uniformly per town.

    ``size_m`` is ``(width along x, height along y)``; each must be a whole number of cells.
    ``building_width_m`` is measured along the street, ``building_depth_m`` away from it, and
    ``arm_thickness_m`` is the wing thickness of L and C buildings (at least two cells, so
    thin diagonal wings still rasterise as solid walls).  ``street_bend_m`` is the amplitude of
    the street's sideways sine offset; ``street_bend_cycles`` how many sine periods span the
    map diagonal.
    """

    size_m: tuple[float, float] = (100.0, 100.0)
    resolution_m: float = 0.5
    street_width_m: Range = (6.0, 10.0)
    street_bend_m: Range = (0.0, 15.0)
    street_bend_cycles: Range = (0.3, 1.0)
    centre_jitter_frac: float = 0.15
    n_buildings: tuple[int, int] = (6, 14)
    building_types: tuple[str, ...] = BUILDING_TYPES
    building_width_m: Range = (6.0, 14.0)
    building_depth_m: Range = (6.0, 14.0)
    arm_thickness_m: Range = (2.5, 5.0)
    setback_m: Range = (1.0, 5.0)
    spacing_m: Range = (2.0, 6.0)
    min_gap_m: float = 2.0
    angle_jitter_deg: float = 10.0
    open_field_prob: float = 0.3
    open_field_fraction: Range = (0.3, 0.6)
    edge_margin_m: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.size_m, (str, bytes)) or not hasattr(self.size_m, "__len__") \
                or len(self.size_m) != 2:
            raise InputError(f"size_m must be (width_m, height_m), got {self.size_m!r}")
        res = check_number("resolution_m", self.resolution_m, low=MIN_RESOLUTION_M,
                           high=MAX_RESOLUTION_M)
        w = check_positive("size_m width", self.size_m[0])
        h = check_positive("size_m height", self.size_m[1])
        object.__setattr__(self, "size_m", (w, h))
        for name, v in (("size_m width", w), ("size_m height", h)):
            cells = v / res
            if abs(cells - round(cells)) > 1e-6 or round(cells) < 1:
                raise InputError(
                    f"{name} {v} must be a whole number (>= 1) of cells of "
                    f"resolution_m {self.resolution_m}"
                )
        # before anything is allocated: a town of 1e6 m would otherwise start a 2M x 2M store
        check_cell_count(f"size_m {w:g} x {h:g} m at resolution_m {res:g}: a grid", self.shape)
        for name in ("street_width_m", "building_width_m", "building_depth_m",
                     "arm_thickness_m", "street_bend_cycles"):
            check_interval(name, getattr(self, name))
        for name in ("street_bend_m", "setback_m", "spacing_m"):
            check_interval(name, getattr(self, name), allow_zero=True)
        check_interval("open_field_fraction", self.open_field_fraction, allow_zero=True)
        check_range("open_field_fraction max", self.open_field_fraction[1], 0.0, 1.0)
        nb = self.n_buildings
        if isinstance(nb, (str, bytes)) or not hasattr(nb, "__len__") or len(nb) != 2:
            raise InputError(f"n_buildings must be (min, max) integers with 0 <= min <= max, got {nb!r}")
        lo = check_int("n_buildings min", nb[0], 0, MAX_BUILDINGS)
        check_int("n_buildings max", nb[1], lo, MAX_BUILDINGS)
        if isinstance(self.building_types, (str, bytes)):
            raise InputError(f"building_types must be a list of types from "
                             f"{', '.join(BUILDING_TYPES)}, got {self.building_types!r}")
        types = tuple(self.building_types)
        object.__setattr__(self, "building_types", types)
        for t in types:  # first, so that the set below only sees names
            check_choice("building type", t, BUILDING_TYPES)
        if not types or len(set(types)) != len(types):
            raise InputError(
                f"building_types must be a non-empty list of distinct types from "
                f"{', '.join(BUILDING_TYPES)}, got {self.building_types!r}"
            )
        if self.arm_thickness_m[0] < 2 * res:
            raise InputError(
                f"arm_thickness_m min {self.arm_thickness_m[0]} must be at least two cells "
                f"({2 * res} m) so wings rasterise as solid walls"
            )
        check_range("centre_jitter_frac", self.centre_jitter_frac, 0.0, 0.5)
        check_positive("min_gap_m", self.min_gap_m, allow_zero=True)
        check_range("angle_jitter_deg", self.angle_jitter_deg, 0.0, 45.0)
        check_range("open_field_prob", self.open_field_prob, 0.0, 1.0)
        check_positive("edge_margin_m", self.edge_margin_m, allow_zero=True)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(rows, cols)`` = ``(height, width)`` in cells."""
        return (round(self.size_m[1] / self.resolution_m), round(self.size_m[0] / self.resolution_m))


@dataclass(frozen=True, eq=False)
class Town:
    """One generated town: the ground-truth grid plus the geometry it was drawn from.

    ``grid`` holds only free and occupied cells; ``labels`` (``int32``, same shape) holds the
    building id ``1..N`` of each occupied cell and 0 elsewhere, in the order of ``buildings``
    and ``building_types``.  ``street`` is the street polygon and ``street_centreline`` its
    centre line, both clipped to the map.
    """

    grid: OccupancyGrid
    labels: np.ndarray
    buildings: tuple[Polygon, ...]
    building_types: tuple[str, ...]
    street: BaseGeometry
    street_centreline: BaseGeometry
    street_width_m: float
    open_field: bool
    config: TownConfig = field(repr=False)
    version: str = TOWN_VERSION
    seed: int | tuple[int, ...] | None = None

    @property
    def n_buildings(self) -> int:
        return len(self.buildings)

    def metadata(self) -> dict:
        """A YAML/JSON-ready description: generator version, seed, config and summary."""
        seed = list(self.seed) if isinstance(self.seed, tuple) else self.seed
        return {
            "generator": "genexplore.town",  # a stored identifier of the town family, not a module path
            "version": self.version,
            "seed": seed,
            "n_buildings": self.n_buildings,
            "building_types": list(self.building_types),
            "street_width_m": round(float(self.street_width_m), 6),
            "open_field": bool(self.open_field),
            "config": to_dict(self.config),
        }


def _uniform(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


def _street_centreline(cfg: TownConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Densely sampled centreline points ``[n, 2]`` and their arc lengths ``[n]``."""
    w, h = cfg.size_m
    diag = math.hypot(w, h)
    cx = w / 2 + rng.uniform(-1, 1) * cfg.centre_jitter_frac * w
    cy = h / 2 + rng.uniform(-1, 1) * cfg.centre_jitter_frac * h
    theta = rng.uniform(0.0, math.pi)
    amp = _uniform(rng, cfg.street_bend_m)
    cycles = _uniform(rng, cfg.street_bend_cycles)
    phase = rng.uniform(0.0, 2 * math.pi)
    step = min(1.0, cfg.resolution_m * 2)
    n = int(math.ceil(2 * diag / step)) + 1
    s = np.linspace(-diag, diag, n)
    offset = amp * np.sin(2 * math.pi * cycles * s / diag + phase)
    d = np.array([math.cos(theta), math.sin(theta)])
    nrm = np.array([-d[1], d[0]])
    pts = np.array([cx, cy]) + s[:, None] * d + offset[:, None] * nrm
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    return pts, arc


def _footprint(kind: str, w: float, d: float, t: float, flip_x: bool, flip_y: bool) -> np.ndarray:
    """Local outline ``[k, 2]``: x along the street in ``[-w/2, w/2]``, y away from it in ``[0, d]``."""
    x0, x1 = -w / 2, w / 2
    if kind == "rect":
        pts = [(x0, 0), (x1, 0), (x1, d), (x0, d)]
    elif kind == "L":
        pts = [(x0, 0), (x1, 0), (x1, t), (x0 + t, t), (x0 + t, d), (x0, d)]
    else:  # "C": base bar plus two wings
        pts = [(x0, 0), (x1, 0), (x1, d), (x1 - t, d), (x1 - t, t), (x0 + t, t), (x0 + t, d), (x0, d)]
    arr = np.asarray(pts, dtype=np.float64)
    if flip_x:
        arr[:, 0] = -arr[:, 0]
    if flip_y:
        arr[:, 1] = d - arr[:, 1]
    return arr


def _draw_shape(cfg: TownConfig, rng: np.random.Generator, kind: str) -> tuple[float, float, float]:
    """Width, depth and arm thickness for one building of type ``kind``."""
    t = _uniform(rng, cfg.arm_thickness_m)
    w = _uniform(rng, cfg.building_width_m)
    d = _uniform(rng, cfg.building_depth_m)
    if kind == "L":
        w, d = max(w, t + MIN_COURTYARD_M), max(d, t + MIN_COURTYARD_M)
    elif kind == "C":
        w, d = max(w, 2 * t + MIN_COURTYARD_M), max(d, t + MIN_COURTYARD_M)
    return w, d, t


def _rasterise(polygons: list[Polygon], shape: tuple[int, int], res: float) -> np.ndarray:
    """Building ids per cell: a cell belongs to a building when its centre lies inside it."""
    from matplotlib.path import Path as MplPath  # C++ point-in-polygon, ~20x skimage's here

    labels = np.zeros(shape, dtype=np.int32)
    for i, poly in enumerate(polygons, start=1):
        xy = np.asarray(poly.exterior.coords) / res - 0.5  # (col, row) of cell centres
        c0, r0 = np.maximum(np.floor(xy.min(axis=0)).astype(int) - 1, 0)
        c1, r1 = np.minimum(np.ceil(xy.max(axis=0)).astype(int) + 2, (shape[1], shape[0]))
        if c1 <= c0 or r1 <= r0:
            continue
        rows, cols = np.mgrid[r0:r1, c0:c1]
        centres = np.column_stack([cols.ravel(), rows.ravel()]).astype(np.float64)
        sub = MplPath(xy).contains_points(centres).reshape(rows.shape)
        labels[r0:r1, c0:c1][sub] = i
    return labels


def generate_town(
    config: TownConfig,
    rng: np.random.Generator,
    *,
    seed: int | tuple[int, ...] | None = None,
) -> Town:
    """Generate one town from ``config``, drawing only from ``rng``.

    ``seed`` is not used for drawing; it is recorded in :meth:`Town.metadata` so a saved map
    says how to regenerate it (see :func:`town_from_seed`).
    """
    if not isinstance(config, TownConfig):
        raise InputError(f"config must be a TownConfig, got {type(config).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    cfg = config
    w_m, h_m = cfg.size_m
    map_box = box(0.0, 0.0, w_m, h_m)
    inner = box(cfg.edge_margin_m, cfg.edge_margin_m, w_m - cfg.edge_margin_m, h_m - cfg.edge_margin_m)
    shapely.prepare(inner)

    pts, arc = _street_centreline(cfg, rng)
    street_width = _uniform(rng, cfg.street_width_m)
    half = street_width / 2
    # Only the part of the street near the map matters for placement and drawing.
    near = (pts[:, 0] > -half - 1) & (pts[:, 0] < w_m + half + 1) & (pts[:, 1] > -half - 1) \
        & (pts[:, 1] < h_m + half + 1)
    idx = np.flatnonzero(near)
    if idx.size == 0:  # on a map smaller than the street's bend the street can pass it by:
        idx = np.array([int(np.argmin(np.hypot(pts[:, 0] - w_m / 2, pts[:, 1] - h_m / 2)))])  # nearest point
    lo_i, hi_i = int(idx[0]), int(idx[-1])
    centreline = LineString(pts[max(lo_i - 2, 0): hi_i + 3])
    street_full = centreline.buffer(half, cap_style="flat")
    shapely.prepare(street_full)
    inside = np.flatnonzero(
        (pts[:, 0] >= 0) & (pts[:, 0] <= w_m) & (pts[:, 1] >= 0) & (pts[:, 1] <= h_m)
    )
    if inside.size == 0:  # the street runs beside the map, not through it: place along its near part
        inside = idx
    s_lo, s_hi = float(arc[inside[0]]), float(arc[inside[-1]])

    open_field = bool(rng.random() < cfg.open_field_prob)
    if open_field:
        keep = (s_hi - s_lo) * (1.0 - _uniform(rng, cfg.open_field_fraction))
        if rng.random() < 0.5:
            s_hi = s_lo + keep
        else:
            s_lo = s_hi - keep

    tangent = np.gradient(pts, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    jitter = math.radians(cfg.angle_jitter_deg)
    clearance = float(cfg.setback_m[0])

    kept: list[Polygon] = []
    kinds: list[str] = []
    for side in (1.0, -1.0):
        s = s_lo + _uniform(rng, (0.0, cfg.spacing_m[1]))
        while s < s_hi:
            kind = str(rng.choice(cfg.building_types))
            bw, bd, bt = _draw_shape(cfg, rng, kind)
            local = _footprint(kind, bw, bd, bt, bool(rng.random() < 0.5), bool(rng.random() < 0.5))
            setback = _uniform(rng, cfg.setback_m)
            angle = rng.uniform(-jitter, jitter)
            s_mid = s + bw / 2
            s += bw + _uniform(rng, cfg.spacing_m)
            if s_mid > s_hi:
                break
            px = np.interp(s_mid, arc, pts[:, 0])
            py = np.interp(s_mid, arc, pts[:, 1])
            k = min(int(np.searchsorted(arc, s_mid)), len(arc) - 1)
            tx, ty = tangent[k]
            c, sn = math.cos(angle), math.sin(angle)
            ux, uy = c * tx - sn * ty, sn * tx + c * ty  # along-street axis, jittered
            vx, vy = -uy * side, ux * side  # away-from-street axis
            ox = px + side * -ty * (half + setback)
            oy = py + side * tx * (half + setback)
            world = np.column_stack([
                ox + local[:, 0] * ux + local[:, 1] * vx,
                oy + local[:, 0] * uy + local[:, 1] * vy,
            ])
            poly = Polygon(world)
            for _ in range(3):  # a jittered corner or a bend came too close: push it out
                gap = poly.distance(street_full)
                if gap >= clearance:
                    break
                shift = clearance - gap + 0.05
                poly = shapely.affinity.translate(poly, vx * shift, vy * shift)
            else:
                continue
            if not inner.contains(poly):
                continue
            if any(poly.distance(other) < cfg.min_gap_m for other in kept):
                continue
            kept.append(poly)
            kinds.append(kind)

    target = int(rng.integers(cfg.n_buildings[0], cfg.n_buildings[1] + 1))
    if len(kept) > target:
        chosen = np.sort(rng.choice(len(kept), size=target, replace=False))
        kept = [kept[i] for i in chosen]
        kinds = [kinds[i] for i in chosen]

    labels = _rasterise(kept, cfg.shape, cfg.resolution_m)
    cells = np.where(labels > 0, OCCUPIED, FREE).astype(np.uint8)
    grid = OccupancyGrid(cells, cfg.resolution_m, (0.0, 0.0))
    street = street_full.intersection(map_box)
    return Town(
        grid=grid,
        labels=labels,
        buildings=tuple(kept),
        building_types=tuple(kinds),
        street=street,
        street_centreline=centreline.intersection(map_box),
        street_width_m=street_width,
        open_field=open_field,
        config=cfg,
        version=TOWN_VERSION,
        seed=seed,
    )


def town_from_seed(seed: int | tuple[int, ...], config: TownConfig | None = None) -> Town:
    """Generate the town for ``seed`` (an int, or a tuple such as ``(base_seed, map_index)``).

    The generator is ``numpy.random.default_rng(numpy.random.SeedSequence(seed))``; the seed is
    recorded in the town's metadata.
    """
    seed, rng = seeded_generator(seed)
    return generate_town(config if config is not None else TownConfig(), rng, seed=seed)
