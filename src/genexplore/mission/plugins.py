"""The mission's two plug-in points: the task allocator and the path planner.

:class:`~genexplore.mission.loop.Simulation` takes both as constructor arguments (a registered
name, a factory, or None for the default), so another allocator or planner is written against
these protocols without touching the loop:

* :class:`Allocator` (registry :data:`ALLOCATORS`, default ``"acbba"``): every prediction
  period the loop updates the task pool, prices the tasks under the reward, and hands the
  allocator an :class:`AllocationRequest`: the team map, the robots' positions, the pool with
  its task ids, positions and rewards, the uncertainty field, and the travel-time function the
  mission prices travel with (robot -> task: geodesic on the known map).  The allocator returns
  an :class:`Assignment`: per robot, a queue of task ids in driving order (the robot drives to
  the first; ids that are not in the pool are ignored; a robot left out stays idle), plus the
  messages it sent and whether it converged (logged).  An allocator may keep state between
  calls (ACBBA's team is warm-started).  A nearest-frontier baseline, for instance, reads the
  frontier clusters of ``request.team_map`` (:func:`genexplore.allocation.clusters.frontier_clusters`),
  prices each robot's way to them with ``request.travel_time`` and queues the pool's task in
  the cluster it picks (every cluster of ``min_frontier_cells`` cells holds a frontier task).
* :class:`Planner` (registry :data:`PLANNERS`, default ``"grid"``): plans paths on the team
  map (``update`` then ``plan``), prices travel (``travel_time_s``) and says which cells one
  obstacle blocks for the robot's centre (``offsets``), which the motion rule stamps around
  newly seen obstacles to decide which paths they cut (:class:`genexplore.mission.world.Motion`).

A factory is called once per trial: ``ALLOCATORS`` entries take an :class:`AllocatorSetup`
(the config, the trial's network stream, the starts, the travel-time function) and
``PLANNERS`` entries take ``(config, world)``.  The defaults reproduce the mission as it was
(the same calls in the same order), so trial logs do not change.  No config field names the
plug-ins: a saved trial log stays what it was, and a trial with another plug-in is the
caller's choice (``Simulation(..., allocator=..., planner=...)``).

Registries (:class:`genexplore.core.registry.Registry`) refuse a taken name unless
``replace=True``; installed packages may add entries through the entry-point groups
``genexplore.allocators`` and ``genexplore.planners``.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from genexplore.allocation.allocator import (  # noqa: F401 - the protocol is part of this module's face
    AllocationRequest,
    Allocator,
    AllocatorSetup,
    Assignment,
    TravelTime,
)
from genexplore.core.errors import InputError
from genexplore.core.registry import Registry

AllocatorFactory = Callable[[AllocatorSetup], Allocator]


class ACBBAAllocator:
    """The mission's allocator: one :class:`~genexplore.allocation.acbba.Team` for the whole
    trial (warm start), told the robots' positions and the priced tasks before each run, cut
    after ``acbba_max_messages`` messages.  With ``goal_margin`` > 0 it is also told each
    robot's current goal (``request.goals``): a robot keeps it unless a new bundle is better by
    that relative margin (:meth:`genexplore.allocation.acbba.Team.set_goals`); at 0 the team is
    never told, so the allocation is the paper's."""

    def __init__(self, setup: AllocatorSetup):
        from genexplore.allocation.acbba import Team

        cfg = setup.config
        self.max_messages = cfg.acbba_max_messages
        self.goal_margin = float(cfg.goal_margin)
        self.team = Team(_position_map(setup.starts_m), cfg.acbba, cfg.network, setup.rng,
                         travel_time=setup.travel_time)

    def allocate(self, request: AllocationRequest) -> Assignment:
        from genexplore.allocation.acbba import Task

        self.team.set_positions(_position_map(request.positions_m))
        self.team.set_tasks([Task(int(i), float(p[0]), float(p[1]), float(c))
                             for i, p, c in zip(request.task_ids, request.tasks_m, request.rewards)])
        if self.goal_margin > 0:
            self.team.set_goals(request.goals, self.goal_margin)
        alloc = self.team.run(max_messages=self.max_messages)
        return Assignment({int(k): list(v) for k, v in alloc.paths.items()}, int(alloc.n_messages),
                          bool(alloc.converged))


def _position_map(positions_m: np.ndarray) -> dict[int, tuple[float, float]]:
    return {i: (float(xy[0]), float(xy[1])) for i, xy in enumerate(positions_m)}


ALLOCATORS: Registry[AllocatorFactory] = Registry("allocator", entry_point_group="genexplore.allocators")
ALLOCATORS.register("acbba", ACBBAAllocator)
ALLOCATORS.register("nearest-frontier", "genexplore.allocation.frontier:NearestFrontierAllocator")
ALLOCATORS.register("coordinated-frontier", "genexplore.allocation.frontier:CoordinatedFrontierAllocator")
DEFAULT_ALLOCATOR = "acbba"


def register_allocator(name: str, factory: AllocatorFactory | str, *, replace: bool = False) -> None:
    """Add an allocator factory (or a lazy ``"module:attr"``) under ``name`` (:data:`ALLOCATORS`)."""
    ALLOCATORS.register(name, factory, replace=replace)


def make_allocator(allocator: str | AllocatorFactory | Allocator | None, setup: AllocatorSetup) -> Allocator:
    """The allocator for one trial: None (the default), a registered name, a factory (called
    with ``setup``) or an allocator object (used as it is)."""
    if not isinstance(allocator, type) and isinstance(allocator, Allocator):
        return allocator
    factory = ALLOCATORS.get(DEFAULT_ALLOCATOR if allocator is None else allocator) \
        if allocator is None or isinstance(allocator, str) else allocator
    if not callable(factory):
        raise InputError(f"allocator must be a name, a factory or an object with allocate(), got {allocator!r}")
    return factory(setup)


# --------------------------------------------------------------------------------------------
# the planner
# --------------------------------------------------------------------------------------------
@runtime_checkable
class Planner(Protocol):
    """Plans the robots' paths on the team map (module docstring;
    :class:`~genexplore.robot.planner.GridPlanner` is the reference)."""

    #: (row, col) offsets of the cells one occupied cell blocks for the robot's centre
    offsets: tuple[np.ndarray, np.ndarray]

    def update(self, observed_cells: np.ndarray) -> None:
        """Take the team map (``uint8`` CellState array) after it changed."""

    def plan(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None:
        """Waypoints ``[P, 2]`` from ``start_xy`` (first) to the goal, or None if unreachable."""

    def travel_time_s(self, start_xy: np.ndarray, goals_xy: np.ndarray, speed_mps: float) -> np.ndarray:
        """Expected travel time (s) from ``start_xy`` to each goal ``[N, 2]``; inf if unreachable."""


PlannerFactory = Callable[[Any, Any], Planner]

#: The cell size (m) of the search behind the travel times the allocator prices, on maps with
#: finer cells (:meth:`genexplore.robot.planner.GridPlanner.travel_time_s`; the paths are still
#: planned on the map's own cells): a 0.1 m floor plan then costs the allocator what the same
#: floor at the towns' 0.5 m does, and a town's travel times stay those of its own cells.  A
#: module constant rather than a config field, so that configs, trial logs and experiment
#: folders stay as they were.
TRAVEL_CELL_M = 0.5


def _grid_kw(config: Any, world: Any) -> dict[str, Any]:
    return dict(robot_radius_m=config.robot_radius_m, origin_m=world.origin_m,
                goal_tolerance_m=float(config.tasks.reach_radius_m), travel_cell_m=TRAVEL_CELL_M)


def grid_planner(config: Any, world: Any) -> Planner:
    """The mission's planner: :class:`~genexplore.robot.planner.GridPlanner` on the world's cells."""
    from genexplore.robot.planner import GridPlanner

    return GridPlanner(world.resolution_m, **_grid_kw(config, world))


def straight_first_planner(config: Any, world: Any) -> Planner:
    """The env's planner: the straight line when it is clear, else the grid planner's path
    (:class:`~genexplore.robot.planner.StraightFirstPlanner`)."""
    from genexplore.robot.planner import StraightFirstPlanner

    return StraightFirstPlanner(world.resolution_m, **_grid_kw(config, world))


PLANNERS: Registry[PlannerFactory] = Registry("planner", entry_point_group="genexplore.planners")
PLANNERS.register("grid", grid_planner)
PLANNERS.register("straight_first", straight_first_planner)
DEFAULT_PLANNER = "grid"


def register_planner(name: str, factory: PlannerFactory | str, *, replace: bool = False) -> None:
    """Add a planner factory ``(config, world) -> Planner`` under ``name`` (:data:`PLANNERS`)."""
    PLANNERS.register(name, factory, replace=replace)


def make_planner(planner: str | PlannerFactory | Planner | None, config: Any, world: Any) -> Planner:
    """The planner for one trial: None (the default), a registered name, a factory (called with
    ``(config, world)``) or a planner object (used as it is)."""
    if not isinstance(planner, type) and isinstance(planner, Planner):
        return planner
    factory = PLANNERS.get(DEFAULT_PLANNER if planner is None else planner) \
        if planner is None or isinstance(planner, str) else planner
    if not callable(factory):
        raise InputError(f"planner must be a name, a factory or a planner object, got {planner!r}")
    return factory(config, world)
