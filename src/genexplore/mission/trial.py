"""One trial from start to end: choose the starts, load the predictor, run the simulation.

Randomness: the trial's generator is split into independent streams (starts, tasks, network,
predictor: :func:`genexplore.mission.world.mission_streams`, the one place that knows the
layout), so the starts depend only on the trial's seed, not on the reward setting: every
reward of one trial starts from the same cells.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from genexplore.core.config import check_instance
from genexplore.core.errors import InputError
from genexplore.mission.config import MissionConfig
from genexplore.mission.log import TrialLog
from genexplore.mission.loop import Simulation
from genexplore.mission.world import mission_streams, simulation_grid
from genexplore.world.grid import OccupancyGrid

__all__ = ["REFERENCE_RESOLUTION_M", "check_predictor_name", "check_starts", "choose_starts", "run_trial",
           "scale_to_resolution", "simulation_grid"]


def choose_starts(truth: OccupancyGrid, config: MissionConfig, rng: np.random.Generator) -> np.ndarray:
    """Start positions ``[n_robots, 2]`` (x_m, y_m, cell centres) on free cells.

    ``start="together"`` deploys the team at one random free edge cell and its nearest free
    edge neighbours at least ``start_spacing_m`` apart (a team dropped off at the map
    boundary); ``"scattered"`` picks distinct random edge cells; ``"region"`` deploys the team
    together (as ``"together"``) from a random cell of the largest free region
    (:func:`genexplore.world.starts.region_start_cells`), for maps whose edge is all wall.  Cells unknown in the map
    are outside the world and never a start.  Raises :class:`InputError` when the map has no
    candidate cell or too few for the team.
    """
    from genexplore.world.starts import edge_start_cells, region_start_cells

    grid = simulation_grid(truth)
    if config.start == "region":
        cand = region_start_cells(grid, config.n_robots, config.robot_radius_m)
    else:
        cand = edge_start_cells(grid, config.n_robots, config.robot_radius_m)
    n = config.n_robots
    where = "region" if config.start == "region" else "edge"
    if config.start == "scattered":
        chosen = cand[rng.choice(len(cand), size=n, replace=False)]
    else:
        first = cand[rng.integers(len(cand))]
        order = np.argsort(np.hypot(*(cand - first).T), kind="stable")
        spacing = config.start_spacing_m / truth.resolution_m
        picked = [first]
        for idx in order:
            c = cand[idx]
            if all(np.hypot(*(c - p)) >= spacing - 1e-9 for p in picked):
                picked.append(c)
            if len(picked) == n:
                break
        if len(picked) < n:
            raise InputError(
                f"map has no {n} free {where} cells at least start_spacing_m={config.start_spacing_m} m "
                f"apart for the team"
            )
        chosen = np.stack(picked)
    x, y = truth.cell_to_world(chosen[:, 0], chosen[:, 1])
    return np.stack([x, y], axis=1)


def check_starts(truth: OccupancyGrid, starts_m: Any, n_robots: int,
                 robot_radius_m: float | None = None) -> np.ndarray:
    """Given starts ``[n_robots, 2]`` (x_m, y_m in the map frame) as float64; a start outside
    the map, in an obstacle or outside the world (a cell unknown in the map file), closer to an
    obstacle than ``robot_radius_m`` (when given: the robot's disc would overlap it, and its
    planner could not leave the start), or a count other than ``n_robots``, raises
    :class:`InputError` naming it."""
    from genexplore.world.grid import FREE
    from genexplore.world.starts import clearance_cells, obstacle_distance

    arr = np.asarray(starts_m, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.isfinite(arr).all():
        raise InputError(f"starts must be [n, 2] finite (x_m, y_m) pairs, got shape {arr.shape}")
    if len(arr) != n_robots:
        raise InputError(f"{len(arr)} start(s) given for n_robots={n_robots}")
    (ox, oy), (w, h) = truth.origin_m, truth.size_m
    for x, y in arr:
        row, col = truth.world_to_cell(x, y)
        if not truth.in_bounds(row, col):
            raise InputError(
                f"start ({x:g}, {y:g}) is outside the map, which spans x {ox:g}..{ox + w:g} m, "
                f"y {oy:g}..{oy + h:g} m"
            )
        state = truth.cells[int(row), int(col)]
        if state != FREE:
            what = "an obstacle" if state != 0 else "a cell unknown in the map (outside the world)"
            raise InputError(f"start ({x:g}, {y:g}) is inside {what}; choose a free cell")
    if robot_radius_m is not None:
        dist = None
        for x, y in arr:
            row, col = (int(v) for v in truth.world_to_cell(x, y))
            dist = obstacle_distance(truth) if dist is None else dist
            if dist[row, col] < clearance_cells(robot_radius_m, truth.resolution_m) - 1e-9:
                gap_m = max(float(dist[row, col]) - 0.5, 0.0) * truth.resolution_m
                raise InputError(
                    f"start ({x:g}, {y:g}) is {gap_m:.2f} m from the nearest obstacle, less than the "
                    f"robot radius {robot_radius_m:g} m (robot_radius_m); move it away from the wall"
                )
    return arr


def check_predictor_name(name: str) -> None:
    """A registered predictor name, ``default`` or an existing checkpoint folder; else InputError.

    A cheap check for a command that must refuse a bad name before long work; the loader
    (:func:`genexplore.predictors.load_predictor`) makes the same decision when it loads."""
    from pathlib import Path

    from genexplore.predictors import available_predictors

    if not isinstance(name, str) or not name:
        raise InputError(f"predictor must be a name or a checkpoint folder, got {name!r}")
    if name in available_predictors() or Path(name).is_dir():
        return
    raise InputError(
        f"unknown predictor {name!r}; allowed: {', '.join(available_predictors())} or a checkpoint folder"
    )


def run_trial(
    truth: Any,
    config: MissionConfig,
    rng: np.random.Generator,
    *,
    predictor: Any = None,
    progress: bool = False,
    starts_m: Any = None,
    allocator: Any = None,
    planner: Any = None,
    sampler: Any = None,
) -> TrialLog:
    """Run one exploration trial on ``truth`` (a :class:`~genexplore.world.town.Town` or an
    :class:`~genexplore.world.grid.OccupancyGrid`) and return its :class:`TrialLog`.

    ``predictor`` overrides ``config.predictor`` (an already loaded predictor, so that a batch of
    trials loads the model once); otherwise ``config.predictor`` is loaded here, and a name that
    names nothing is refused here.  Bad input (a map with no free edge cell to start from, more
    robots than start cells, an unknown predictor) raises :class:`InputError` before any work.
    ``starts_m`` ``[n_robots, 2]`` (x_m, y_m) gives the starts (checked by :func:`check_starts`)
    instead of :func:`choose_starts`; the start stream is drawn either way, so the other
    streams do not depend on it.  ``allocator`` and ``planner`` replace the default ACBBA
    allocator and grid planner (a registered name, a factory or an object:
    :mod:`genexplore.mission.plugins`); the log does not record them.  ``sampler`` overrides
    ``config.sampler`` the way ``predictor`` overrides ``config.predictor`` (it is used only
    when ``config.sampler`` names one).
    """
    check_instance("config", config, MissionConfig)
    check_instance("rng", rng, np.random.Generator)
    town_meta = None
    if isinstance(truth, OccupancyGrid):
        grid = truth
    elif isinstance(getattr(truth, "grid", None), OccupancyGrid):
        grid = truth.grid
        town_meta = truth.metadata() if hasattr(truth, "metadata") else None
    else:
        raise InputError(f"truth must be a Town or an OccupancyGrid, got {type(truth).__name__}")
    streams = mission_streams(rng)
    if starts_m is None:
        starts = choose_starts(grid, config, streams.starts)
    else:
        starts = check_starts(grid, starts_m, config.n_robots, config.robot_radius_m)
    if predictor is None:
        from genexplore.predictors import load_predictor

        predictor = load_predictor(config.predictor)
    return Simulation(grid, config, predictor, starts, town_meta, streams.simulation,
                      allocator=allocator, planner=planner, sampler=sampler).run(progress)


#: The cell size the mission's cell-counted defaults were chosen at (the towns' 0.5 m).
REFERENCE_RESOLUTION_M = 0.5


def scale_to_resolution(config: MissionConfig, resolution_m: float,
                        reference_m: float = REFERENCE_RESOLUTION_M) -> MissionConfig:
    """``config`` for a map of ``resolution_m`` cells that behaves like ``config`` on a map of
    ``reference_m`` cells of the same size in metres.

    Everything physical is already in metres (lidar range, robot radius, speed, task spacing
    and reach, the reward box); three settings count cells and are rescaled: the smallest
    frontier (a length, times ``reference_m / resolution_m``, but at most the robot's width in
    cells on a finer map, so a door the robot passes is a frontier), the smallest uncertain cluster
    (an area, times its square), and the lidar's rays, raised so that neighbouring rays at full
    range are at most one cell apart (360 rays at 10 m are 0.17 m apart, more than a 0.1 m
    cell, which would leave unseen speckles that become tasks).  At ``reference_m`` it returns
    ``config`` itself."""
    import dataclasses

    from genexplore.core.config import check_number

    res = check_number("resolution_m", resolution_m, low=1e-3, high=100.0)
    if abs(res - reference_m) < 1e-12:
        return config
    ratio = reference_m / res
    # the smallest frontier a task is proposed at: as long as the reference's (a length), but
    # never longer than the robot is wide, so a door the robot fits through is a frontier
    # (a 4 m frontier at 0.1 m cells would leave every door of a floor plan without a task)
    min_frontier = config.tasks.min_frontier_cells * ratio
    if ratio > 1.0:
        min_frontier = min(min_frontier, max(1.0, 2.0 * config.robot_radius_m / res))
    tasks = dataclasses.replace(
        config.tasks,
        min_frontier_cells=max(1, int(round(min_frontier))),
        min_uncertainty_cells=max(1, int(round(config.tasks.min_uncertainty_cells * ratio * ratio))))
    rays = max(config.lidar.n_rays, int(np.ceil(2.0 * np.pi * config.lidar.range_m / res)))
    return dataclasses.replace(config, tasks=tasks, lidar=dataclasses.replace(config.lidar, n_rays=rays))
