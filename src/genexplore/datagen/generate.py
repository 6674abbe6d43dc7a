"""Generating the snapshot data set: config, per-map work, local / Ray workers, resume.

The paper's training set is 2000 town maps with 10 bounce-walk rollouts each, snapshotted at
every 10 % of coverage (180,000 snapshots); its test set is 2000 other maps with 3 rollouts
snapshotted at 20/35/50/65/80 % (30,000).  :meth:`DatasetConfig.paper_scale` is that preset.

Floor plans.  With ``floorplan_fraction`` > 0 a share of the maps are procedural floor plans
(:mod:`genexplore.world.floorplan`) instead of towns, brought to the store's cell size and
placed on the towns' canvas with known-free padding, and explored by the random-waypoint walk
(:func:`~genexplore.datagen.robots.run_waypoint_rollout`; the bounce walk rarely finds a door).
A towns-only data set (the default) is byte for byte the one made before floor plans existed.

Work unit and determinism.  One task is one map of one split: draw the town (or floor plan),
run its rollouts, return a :class:`~genexplore.datagen.store.MapBlock`.  A map's seed is
``SeedSequence([seed, split_key, map_index])`` (``split_key`` is the CRC-32 of the split's
name, so a split's maps do not depend on which other splits are generated, and train and test
maps differ); the map's own ``SeedSequence(map_seed)`` spawns one child for the town and one
per rollout.  A block therefore depends only on the config and the map's index, never on the
number of workers or the order in which maps finish.

Writing and resume.  Workers only compute; the parent is the single writer.  It keeps a small
window of maps in flight (so memory stays flat however large the data set), writes each block
as it arrives and only then marks the map done (:class:`~genexplore.datagen.store.StoreWriter`).
Started again with the same config, it skips done maps and recomputes the rest; started with
a different config or seed on an existing store, it refuses.  The parent holds the store's
lock for the whole run, so a second ``generate`` on the same ``--out`` is refused at once
instead of racing it; on a resume it first verifies every done map against its checksums and
generates the damaged ones again (:mod:`genexplore.datagen.store.reader`).
"""

from __future__ import annotations

import contextlib
import math
import time
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from genexplore.core.config import check_instance, check_int, check_number, check_positive, to_dict
from genexplore.core.errors import InputError
from genexplore.core.parallel import check_backend, run_jobs
from genexplore.datagen.defaults import (
    DEFAULT_SEED,
    DEFAULT_TEST_MAPS,
    DEFAULT_TEST_ROLLOUTS,
    DEFAULT_TRAIN_MAPS,
    DEFAULT_TRAIN_ROLLOUTS,
)
from genexplore.datagen.robots import BounceConfig, map_field, run_rollout, run_waypoint_rollout, start_cells
from genexplore.datagen.store import FLUSH_MAPS, MapBlock, SplitLayout, StoreWriter
from genexplore.robot.lidar import LidarConfig
from genexplore.world.floorplan import FLOORPLAN_VERSION, FloorPlanConfig, generate_floorplan
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid, observable_mask
from genexplore.world.town import TOWN_VERSION, TownConfig, generate_town

TRAIN_LEVELS: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
TEST_LEVELS: tuple[float, ...] = (0.2, 0.35, 0.5, 0.65, 0.8)
PAPER_MAPS = 2000
MAX_TOWN_ATTEMPTS = 20
"""Towns drawn for one map before giving up when the robots cannot start in any of them."""


#: Bounds on a split: maps and rollouts per map (the paper's set: 2,000 maps, 90 snapshots each).
MAX_SPLIT_MAPS = 1_000_000
MAX_ROLLOUTS = 10_000


@dataclass(frozen=True)
class SplitConfig:
    """One split of the data set: how many maps, rollouts per map and snapshot levels."""

    name: str = "train"
    n_maps: int = DEFAULT_TRAIN_MAPS
    n_rollouts: int = DEFAULT_TRAIN_ROLLOUTS
    levels: tuple[float, ...] = TRAIN_LEVELS

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise InputError(
                f"split name must be a non-empty identifier (letters, digits, _), got {self.name!r}"
            )
        # far above the paper's 2,000 maps x 90 rollouts, far below what would spin for ever
        check_int(f"split {self.name}: n_maps", self.n_maps, 1, MAX_SPLIT_MAPS)
        check_int(f"split {self.name}: n_rollouts", self.n_rollouts, 1, MAX_ROLLOUTS)
        if isinstance(self.levels, (str, bytes)) or not hasattr(self.levels, "__iter__"):
            raise InputError(f"split {self.name}: levels must be a list of coverage fractions, "
                             f"got {self.levels!r}")
        levels = tuple(check_number(f"split {self.name}: level", v, low=0.0, high=1.0)
                       for v in self.levels)
        if not levels:
            raise InputError(f"split {self.name}: levels must not be empty")
        if any(not (0.0 < v < 1.0) for v in levels):
            raise InputError(
                f"split {self.name}: levels must be coverage fractions in (0, 1), got {levels}"
            )
        if any(b <= a for a, b in zip(levels, levels[1:])):
            raise InputError(f"split {self.name}: levels must be strictly increasing, got {levels}")
        object.__setattr__(self, "levels", levels)

    @property
    def n_snapshots(self) -> int:
        return self.n_maps * self.n_rollouts * len(self.levels)


def _default_splits() -> tuple[SplitConfig, ...]:
    return (
        SplitConfig(name="train", n_maps=DEFAULT_TRAIN_MAPS, n_rollouts=DEFAULT_TRAIN_ROLLOUTS,
                    levels=TRAIN_LEVELS),
        SplitConfig(name="test", n_maps=DEFAULT_TEST_MAPS, n_rollouts=DEFAULT_TEST_ROLLOUTS,
                    levels=TEST_LEVELS),
    )


@dataclass(frozen=True)
class DatasetConfig:
    """The whole data set: seed, splits and the town, robot and lidar models that make it.

    The defaults are a small set (20 + 5 maps, :mod:`genexplore.datagen.defaults`) for demos;
    :meth:`paper_scale` is the paper's.
    The number of workers and the backend are not part of it: they do not change the data.
    """

    seed: int = DEFAULT_SEED
    splits: tuple[SplitConfig, ...] = field(default_factory=_default_splits)
    town: TownConfig = field(default_factory=TownConfig)
    bounce: BounceConfig = field(default_factory=BounceConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    floorplan_fraction: float = 0.0
    """Share of maps that are floor plans instead of towns (0: towns only, the paper's data;
    1: floor plans only).  See :func:`generate_map_block` for how a plan is drawn and stored."""
    floorplan: FloorPlanConfig = field(default_factory=FloorPlanConfig)
    floorplan_bounce: BounceConfig = field(default_factory=lambda: BounceConfig(robot_radius_m=0.2))
    """The bounce walk in floor plans: as in towns, but a robot of 0.2 m radius, which passes a
    door of one 0.5 m cell (the narrowest a 1.1 m door becomes at 0.5 m; a 0.5 m robot would
    stay in the room it started in)."""

    def __post_init__(self) -> None:
        check_int("seed", self.seed, 0, 2**63 - 1)
        splits = tuple(self.splits)
        if not splits:
            raise InputError("splits must hold at least one SplitConfig")
        for s in splits:
            check_instance("each of splits", s, SplitConfig)
        names = [s.name for s in splits]
        if len(set(names)) != len(names):
            raise InputError(f"split names must be unique, got {names}")
        object.__setattr__(self, "splits", splits)
        for name, cls in (("town", TownConfig), ("bounce", BounceConfig), ("lidar", LidarConfig),
                          ("floorplan", FloorPlanConfig), ("floorplan_bounce", BounceConfig)):
            check_instance(name, getattr(self, name), cls)
        check_number("floorplan_fraction", self.floorplan_fraction, low=0.0, high=1.0)
        if self.floorplan_fraction > 0:
            _check_floorplan_fits(self.floorplan, self.town)

    @property
    def floorplan_factor(self) -> int:
        """Fine floor-plan cells per store cell along a side (0.5 m / 0.1 m = 5)."""
        return int(round(self.town.resolution_m / self.floorplan.resolution_m))

    @classmethod
    def paper_scale(cls, seed: int = DEFAULT_SEED, **kwargs: Any) -> "DatasetConfig":
        """2000 training maps x 10 rollouts x 9 levels and 2000 test maps x 3 x 5 (paper)."""
        splits = (
            SplitConfig(name="train", n_maps=PAPER_MAPS, n_rollouts=10, levels=TRAIN_LEVELS),
            SplitConfig(name="test", n_maps=PAPER_MAPS, n_rollouts=3, levels=TEST_LEVELS),
        )
        return cls(seed=seed, splits=splits, **kwargs)

    def split(self, name: str) -> SplitConfig:
        for s in self.splits:
            if s.name == name:
                return s
        raise KeyError(f"no split {name!r}; splits: {', '.join(s.name for s in self.splits)}")

    def with_split(self, name: str, **changes: Any) -> "DatasetConfig":
        """A copy with one split's fields changed (e.g. ``n_maps``)."""
        self.split(name)
        return replace(self, splits=tuple(
            replace(s, **changes) if s.name == name else s for s in self.splits))

    @property
    def n_snapshots(self) -> int:
        return sum(s.n_snapshots for s in self.splits)


def _check_floorplan_fits(plan: FloorPlanConfig, town: TownConfig) -> None:
    """A floor plan is stored on the towns' canvas (``town.shape`` at ``town.resolution_m``):
    its cell size must divide the canvas's by a whole factor and its largest extent must fit."""
    ratio = town.resolution_m / plan.resolution_m
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise InputError(
            f"floorplan.resolution_m {plan.resolution_m:g} must divide town.resolution_m "
            f"{town.resolution_m:g} (the store's cell size) by a whole factor"
        )
    rows, cols = town.shape
    need_r = math.ceil(plan.height_m[1] / town.resolution_m - 1e-9)
    need_c = math.ceil(plan.width_m[1] / town.resolution_m - 1e-9)
    if need_r > rows or need_c > cols:
        raise InputError(
            f"floorplan width_m / height_m max {plan.width_m[1]:g} / {plan.height_m[1]:g} m must fit "
            f"the store's canvas of {town.size_m[0]:g} x {town.size_m[1]:g} m (town.size_m); a plan "
            "is not cut"
        )


def split_key(name: str) -> int:
    """The integer that seeds a split's maps: CRC-32 of its name (stable across runs)."""
    return zlib.crc32(name.encode("utf-8"))


def map_seed(seed: int, split: str, map_index: int) -> int:
    """The 64-bit seed of one map, from ``SeedSequence([seed, split_key(split), map_index])``."""
    ss = np.random.SeedSequence([int(seed), split_key(split), int(map_index)])
    return int(ss.generate_state(1, dtype=np.uint64)[0])


def _robots_fit(town, bounce: BounceConfig) -> bool:
    try:
        start_cells(town.grid, bounce)
    except ValueError:
        return False
    return True


def _map_field_or_none(grid: OccupancyGrid, bounce: BounceConfig, observable: np.ndarray,
                       starts: str = "edge"):
    """The map's :class:`~genexplore.datagen.robots.MapField`, or None when robots cannot start."""
    try:
        return map_field(grid, bounce, observable, starts=starts)
    except ValueError:
        return None


def _floorplan_on_canvas(config: DatasetConfig, rng: np.random.Generator):
    """One floor plan drawn at its own resolution, brought to the store's cell size and placed
    on the store's canvas: ``(truth, labels, pad)`` with ``pad`` the canvas cells outside the plan.

    A coarse cell is occupied when any of its fine cells is (a wall one fine cell thick must
    survive, as when the mission brings a fine map to the predictor's resolution).  The plan
    sits in the canvas's first rows and columns and the rest is solid while the robots walk
    (no free cell outside the outer wall to count towards coverage); the caller then makes it
    known free, which is how the predictor's input encoding pads a map that is smaller than
    its input, so a floor plan looks to a model in training as it does in a mission.  Labels
    (the plan's room ids) are those of each coarse cell's first fine cell.
    """
    plan = generate_floorplan(config.floorplan, rng)
    k = config.floorplan_factor
    fine = plan.grid.cells
    fh, fw = fine.shape
    h, w = -(-fh // k), -(-fw // k)
    padded = np.full((h * k, w * k), FREE, dtype=np.uint8)
    padded[:fh, :fw] = fine
    occupied = (padded.reshape(h, k, w, k) == OCCUPIED).any(axis=(1, 3))
    rows, cols = config.town.shape
    cells = np.full((rows, cols), OCCUPIED, dtype=np.uint8)
    cells[:h, :w] = np.where(occupied, OCCUPIED, FREE)
    labels = np.zeros((rows, cols), dtype=np.int32)
    labels[:h, :w] = plan.labels[::k, ::k][:h, :w]
    pad = np.ones((rows, cols), dtype=bool)
    pad[:h, :w] = False
    grid = OccupancyGrid(cells, config.town.resolution_m, (0.0, 0.0))
    return grid, labels, pad


def _draw_world(config: DatasetConfig, split: str, map_index: int, world_rng: np.random.Generator,
                floorplan: bool):
    """``(truth, labels, pad or None, observable, field, bounce)`` of one map: a town (robots
    start on its edge) or a floor plan (robots start inside), redrawn from the same stream
    while the robots cannot start, at most :data:`MAX_TOWN_ATTEMPTS` times."""
    bounce = config.floorplan_bounce if floorplan else config.bounce
    for _ in range(MAX_TOWN_ATTEMPTS):
        if floorplan:
            grid, labels, pad = _floorplan_on_canvas(config, world_rng)
        else:
            town = generate_town(config.town, world_rng)
            grid, labels, pad = town.grid, town.labels, None
        observable = observable_mask(grid)
        field = _map_field_or_none(grid, bounce, observable, "inside" if floorplan else "edge")
        if field is not None:
            return grid, labels, pad, observable, field, bounce
    where = "free region cells" if floorplan else "free edge cells"
    raise InputError(
        f"map {split}/{map_index}: in {MAX_TOWN_ATTEMPTS} {'floor plans' if floorplan else 'towns'} "
        f"in a row the robots found no {where} to start from; check the "
        f"{'floorplan' if floorplan else 'town'} and bounce configs"
    )


def is_floorplan_map(config: DatasetConfig, split: str, map_index: int) -> bool:
    """Whether map ``map_index`` of ``split`` is a floor plan (drawn from the map's own stream,
    so it does not depend on other maps; always False at ``floorplan_fraction`` 0)."""
    f = config.floorplan_fraction
    if f <= 0.0:
        return False
    if f >= 1.0:
        return True
    kind_ss = np.random.SeedSequence(map_seed(config.seed, split, map_index)).spawn(3)[2]
    return bool(np.random.default_rng(kind_ss).random() < f)


def generate_map_block(config: DatasetConfig, split: str, map_index: int) -> MapBlock:
    """Draw map ``map_index`` of ``split`` and run its rollouts (pure: same input, same block).

    The map is a town, or (with the share ``floorplan_fraction``) a floor plan on the towns'
    canvas (:func:`_floorplan_on_canvas`).  A map where the robots cannot start (a town with no
    free edge cell with room for them, :func:`~genexplore.datagen.robots.start_cells`) is
    replaced by the next one from the same stream, at most :data:`MAX_TOWN_ATTEMPTS` times.
    The map's seed sequence spawns the world's stream, the rollouts' and (third) the draw of
    the map's kind, so a towns-only data set is the same as before floor plans existed.
    """
    scfg = config.split(split)
    ss = np.random.SeedSequence(map_seed(config.seed, split, map_index))
    town_ss, rollout_ss = ss.spawn(2)
    floorplan = is_floorplan_map(config, split, map_index)
    truth, labels, pad, observable, field, bounce = _draw_world(
        config, split, map_index, np.random.default_rng(town_ss), floorplan)
    levels = scfg.levels
    n_r, n_l = scfg.n_rollouts, len(levels)
    h, w = truth.shape
    snaps = np.zeros((n_r, n_l, h, w), dtype=np.uint8)
    cov = np.full((n_r, n_l), np.nan, dtype=np.float32)
    time_s = np.full((n_r, n_l), np.nan, dtype=np.float32)
    valid = np.zeros((n_r, n_l), dtype=bool)
    level_arr = np.asarray(levels)
    for r, child in enumerate(rollout_ss.spawn(n_r)):
        walk = run_waypoint_rollout if floorplan else run_rollout
        rollout = walk(truth, levels, np.random.default_rng(child),
                       config=bounce, lidar=config.lidar, observable=observable, field=field)
        for snap in rollout.snapshots:
            j = int(np.argmin(np.abs(level_arr - float(snap.level))))
            snaps[r, j] = snap.cells
            cov[r, j] = float(snap.coverage)
            time_s[r, j] = float(snap.time_s)
            valid[r, j] = True
    truth_cells = truth.cells.astype(np.uint8, copy=False)
    if pad is not None:  # outside the plan: known free, as the model's input encoding pads
        truth_cells = truth_cells.copy()
        truth_cells[pad] = FREE
        snaps[:, :, pad] = FREE
    return MapBlock(
        map_index=int(map_index),
        truth=truth_cells,
        labels=np.asarray(labels, dtype=np.int32),
        snapshots=snaps,
        coverage=cov,
        time_s=time_s,
        valid=valid,
    )


def _layouts(config: DatasetConfig) -> list[SplitLayout]:
    return [
        SplitLayout(
            name=s.name, n_maps=s.n_maps, n_rollouts=s.n_rollouts, levels=s.levels,
            shape=config.town.shape, resolution_m=config.town.resolution_m,
            split_key=split_key(s.name),
            map_seeds=np.array([map_seed(config.seed, s.name, i) for i in range(s.n_maps)],
                               dtype=np.uint64),
        )
        for s in config.splits
    ]


def store_attrs(config: DatasetConfig) -> dict[str, Any]:
    """Root attributes of a store made from ``config``."""
    from genexplore import __version__

    cfg = to_dict(config)
    attrs = {"town_version": str(TOWN_VERSION)}
    if config.floorplan_fraction > 0:
        attrs["floorplan_version"] = str(FLOORPLAN_VERSION)
    else:  # a towns-only store keeps the attributes it had before floor plans existed
        for key in ("floorplan_fraction", "floorplan", "floorplan_bounce"):
            cfg.pop(key)
    attrs.update({"config": cfg, "seed": int(config.seed), "created_by": f"genexplore {__version__}"})
    return attrs


# -- backends ---------------------------------------------------------------------------------
Task = tuple[str, int]

# -- orchestration ----------------------------------------------------------------------------
@dataclass(frozen=True)
class GenerateResult:
    """What one call of :func:`generate_dataset` did."""

    path: Path
    maps_written: int
    maps_skipped: int
    snapshots_written: int
    elapsed_s: float
    repaired: tuple[str, ...] = ()
    """One line per damaged part found when the store was resumed (its maps were redone)."""

    @property
    def snapshots_per_s(self) -> float:
        return self.snapshots_written / self.elapsed_s if self.elapsed_s > 0 else math.nan


def generate_dataset(
    config: DatasetConfig,
    out: str | Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    on_map_done: Callable[[str, int], None] | None = None,
) -> GenerateResult:
    """Generate (or resume) the data set described by ``config`` into the store ``out``.

    ``workers``: local processes (default: all CPUs; ``1`` runs in this process) or, with
    ``backend="ray"``, Ray tasks in flight (default: the cluster's CPUs).  ``ray_address`` is
    passed to ``ray.init(address=...)`` (``None`` starts a new local Ray).  ``on_map_done`` is
    called after each map is stored (its ``done`` flag follows with the next flush of
    :data:`~genexplore.datagen.store.FLUSH_MAPS` maps, at the latest when the run ends).
    """
    check_backend(backend, workers, ray_address)
    out = Path(out)
    with StoreWriter.open_or_create(out, _layouts(config), store_attrs(config),
                                    progress=progress, flush_maps=FLUSH_MAPS) as writer:
        return _generate_into(writer, config, out, workers=workers, backend=backend,
                              ray_address=ray_address, progress=progress,
                              on_map_done=on_map_done)


def _generate_into(writer: StoreWriter, config: DatasetConfig, out: Path, *, workers: int | None,
                   backend: str, ray_address: str | None, progress: bool,
                   on_map_done: Callable[[str, int], None] | None) -> GenerateResult:
    """The body of :func:`generate_dataset`, run while ``writer`` holds the store's lock."""
    tasks: list[Task] = []
    skipped = 0
    for s in config.splits:
        done = writer.done(s.name)
        skipped += int(done.sum())
        tasks.extend((s.name, int(i)) for i in np.flatnonzero(~done))
    total = skipped + len(tasks)

    # a job is generate_map_block(config, split, map_index): shared config, task (split, i)
    blocks = run_jobs(generate_map_block, tasks, config, backend=backend, workers=workers,
                      address=ray_address)

    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    written = snapshots = 0
    with contextlib.closing(blocks), tqdm(
        total=total, initial=skipped, unit="map", desc=f"dataset {out.name}",
        disable=not progress, dynamic_ncols=True,
    ) as bar:
        for (split, _), block in blocks:
            writer.write_map(split, block)
            written += 1
            snapshots += block.n_valid
            bar.update(1)
            bar.set_postfix(snap_per_s=f"{snapshots / max(time.perf_counter() - t0, 1e-9):.1f}")
            if on_map_done is not None:
                on_map_done(split, block.map_index)
    return GenerateResult(out, written, skipped, snapshots, time.perf_counter() - t0,
                          repaired=tuple(d.describe(out) for d in writer.repaired))


# -- one rollout as a picture -----------------------------------------------------------------
def rollout_gif(
    config: DatasetConfig,
    seed: int,
    out: str | Path,
    *,
    levels: tuple[float, ...] = TRAIN_LEVELS,
    frame_every: int = 4,
    fps: float = 10.0,
    scale: int = 2,
) -> Path:
    """Draw a town from ``seed``, explore it once and write the team map over time as a GIF.

    Uses the town, bounce and lidar models of ``config``; the rollout runs until the last of
    ``levels`` is reached.  Unknown is gray, free white, occupied black, robots coloured
    5 x 5-cell squares; north is up.  Written atomically (a failed run leaves no file).
    """
    from genexplore.world.viz import grid_rgb, robot_colours, save_gif

    if Path(out).suffix.lower() != ".gif":
        raise InputError(f"GIF path must end in .gif, got {out}")
    check_int("seed", seed, 0, 2**63 - 1)
    check_int("frame_every", frame_every, 1)
    check_int("scale", scale, 1, 16)
    check_positive("fps", fps)
    town_ss, rollout_ss = np.random.SeedSequence(int(seed)).spawn(2)
    town = generate_town(config.town, np.random.default_rng(town_ss), seed=int(seed))
    if not _robots_fit(town, config.bounce):
        raise InputError(f"seed {seed}: the robots cannot start in this town (no free edge "
                         "cells with room for them); try another seed")
    rollout = run_rollout(town.grid, levels, np.random.default_rng(rollout_ss),
                          config=config.bounce, lidar=config.lidar, frame_every=frame_every)
    colours = (np.asarray(robot_colours(config.bounce.n_robots))[:, :3] * 255).astype(np.uint8)
    h, w = town.grid.shape
    images = []
    for k, cells in enumerate(rollout.frames):
        rgb = grid_rgb(cells).copy()
        step = min(k * frame_every, rollout.paths_m.shape[1] - 1)
        xy = rollout.paths_m[:, step]
        rows, cols = town.grid.world_to_cell(xy[:, 0], xy[:, 1])
        for colour, r, c in zip(colours, rows, cols):
            rgb[max(r - 2, 0): min(r + 3, h), max(c - 2, 0): min(c + 3, w)] = colour
        rgb = rgb[::-1]  # row 0 is the bottom of the map; an image's first row is its top
        images.append(np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1))
    return save_gif(images, out, fps=fps)
