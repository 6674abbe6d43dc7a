"""The mission's world: the truth, the team map, the robots, and the one rule they move by.

Both the mission's :class:`~genexplore.mission.loop.Simulation` and the learning environment
(:mod:`genexplore.interfaces.env`) are built from these parts, so a robot drives, scans and
re-plans the same way in a trial and in an env episode:

* :class:`World`: the ground truth and what is derived from it once per trial (never shown to
  the team).  **Outside is wall**: cells UNKNOWN in the truth (a ROS map's unmapped
  surroundings) are outside the world; :func:`simulation_grid` turns them into walls (the
  lidar stops at them, no robot enters them), the one place that says so.  The observable
  cells are those of the original truth, so no metric counts an outside cell.
* :class:`TeamMap`: the fused map and what changed in it since it was last read (new
  obstacles, for re-planning; whether the planner's copy is stale).
* :class:`Robot`: position, own map (optional: the env keeps none), goal queue, path.
* :class:`Motion`: **the motion rule**.  A robot drives ``speed_mps * dt_s`` per step along
  its planned path, waypoint to waypoint, toward the first goal of its queue; when it comes
  within ``reach_m`` of the goal or reaches the path's end, that goal is done and the rest of
  the step's distance goes to the next goal.  A goal the planner cannot reach on the known map
  is dropped.  **Never into an obstacle**: every straight move is tested against the truly
  occupied cells (:meth:`Motion.free_segment`: points sampled every quarter cell,
  :func:`~genexplore.robot.planner.segment_hits`; a point off the map counts as a hit); a
  refused move leaves the robot where it is without a path, and it plans again on its next
  step, on the fresher map.  **Re-plan when a newly seen obstacle cuts the path**
  (:meth:`Motion.check_paths`): the footprints of the obstacles seen since the last check (the
  planner's ``offsets``) are stamped into a mask, the rest of each path is tested against it
  (the robot's own cell never blocks it), and a cut path is dropped.  Only new obstacles can
  newly block a path (known cells never change), so this avoids rebuilding the planner's map
  every step.
* :class:`Scene`: one trial's world, team map, lidar, planner, robots and motion, built the
  same way for both users; :meth:`Scene.sense` scans from every robot that moved since its
  last scan (a scan from the same pose sees exactly what the last one saw, so a standing robot
  is skipped; the maps are the same as scanning every robot every step).
* :func:`mission_streams`: **the random-stream layout**, one place for it.  A trial's
  generator is split with ``Generator.spawn`` into :data:`STREAMS` (starts, tasks, network,
  predictor), so each part draws from its own stream and the starts do not depend on the
  reward setting.  :func:`~genexplore.mission.trial.run_trial` and the env both use it (the env
  draws its starts and predictor from the same children as a trial with the same seed).

Decisions: the data engine's bounce walk (:mod:`genexplore.datagen.robots`) keeps its own
collision test, an exact cell walk of each move inside its numba step kernel: it is a
different rule (it also refuses a move that clips an occupied cell's corner by less than the
quarter-cell sampling here can see), and its data sets must stay byte for byte what they were,
so neither side was changed to the other's.  The motion rule keeps the mission's exact arithmetic (positions advance by
``x + dx * (step / dist)`` in float64, the order the mission always used), so trial logs are
unchanged by the move out of the loop; it runs on Python floats, because the loop body runs
``n_robots`` times a step and numpy's per-call overhead would dominate it.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from genexplore.robot.lidar import Lidar
from genexplore.robot.planner import polyline_hits, segment_hits, stamp_offsets
from genexplore.world.grid import OCCUPIED, UNKNOWN, OccupancyGrid, observable_mask

#: The trial's random streams, in the order ``Generator.spawn`` makes them (:func:`mission_streams`).
STREAMS = ("starts", "tasks", "network", "predictor")


class MissionStreams(NamedTuple):
    """The children of a trial's generator (:data:`STREAMS`, in that order)."""

    starts: np.random.Generator
    tasks: np.random.Generator
    network: np.random.Generator
    predictor: np.random.Generator

    @property
    def simulation(self) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
        """(tasks, network, predictor): the streams :class:`~genexplore.mission.loop.Simulation` takes."""
        return self.tasks, self.network, self.predictor


def mission_streams(rng: np.random.Generator) -> MissionStreams:
    """Split ``rng`` into the trial's streams (``rng.spawn(len(STREAMS))``, see the module docstring)."""
    return MissionStreams(*rng.spawn(len(STREAMS)))


def simulation_grid(truth: OccupancyGrid) -> OccupancyGrid:
    """``truth`` as the simulation sees it: cells UNKNOWN in the map file (a ROS map's unmapped
    surroundings) are outside the world, so they are walls; a map without any is returned as it is."""
    outside = truth.cells == UNKNOWN
    if not outside.any():
        return truth
    return OccupancyGrid(np.where(outside, OCCUPIED, truth.cells).astype(np.uint8), truth.resolution_m,
                         truth.origin_m)


class World:
    """The ground truth and what is derived from it once per trial (never shown to the team).

    ``truth``: the map as given (:attr:`truth`); :attr:`cells` is it with the outside walled
    (:func:`simulation_grid`); ``inside`` is None for a truth without outside cells (its trial is
    unchanged), else the cells inside the world, which the all-cells accuracies are restricted to.
    """

    def __init__(self, truth: OccupancyGrid):
        self.truth = truth
        self.grid = simulation_grid(truth)
        self.resolution_m = truth.resolution_m
        self.origin_m = truth.origin_m
        self.shape = truth.shape
        self.inside: np.ndarray | None = None if self.grid is truth else truth.cells != UNKNOWN
        self.cells = np.ascontiguousarray(self.grid.cells)
        self.occupied = self.cells == OCCUPIED
        self.observable = observable_mask(truth)
        self.n_observable = max(int(self.observable.sum()), 1)


class TeamMap:
    """The team's fused map and the bookkeeping of what changed in it since it was last read."""

    def __init__(self, world: World, scan_reach_cells: int):
        self.cells = np.zeros(world.shape, dtype=np.uint8)
        self.grid = OccupancyGrid(self.cells, world.resolution_m, world.origin_m)
        self.n_known_observable = 0
        self.occupied_known = np.zeros(world.shape, dtype=bool)
        self.new_occupied: list[np.ndarray] = []  # (row, col) of obstacles seen since the last check
        self.dirty = True  # the planner's copy of the map is out of date
        self.reach_cells = scan_reach_cells

    def note_scan(self, xy: np.ndarray, n_new: int) -> None:
        """Account for one scan from ``xy`` that revealed ``n_new`` observable cells.

        Planning treats unknown as free, so only newly seen obstacles change plans; the lidar
        only writes cells within its range, so only that window is compared."""
        if not n_new:
            return
        self.n_known_observable += n_new
        k = self.reach_cells
        row, col = self.grid.world_to_cell(xy[0], xy[1])
        r0, c0 = max(int(row) - k, 0), max(int(col) - k, 0)
        win = (slice(r0, r0 + 2 * k + 1), slice(c0, c0 + 2 * k + 1))
        fresh = (self.cells[win] == OCCUPIED) & ~self.occupied_known[win]
        if fresh.any():
            self.occupied_known[win] |= fresh
            rows, cols = np.nonzero(fresh)
            self.new_occupied.append(np.column_stack([rows + r0, cols + c0]))
            self.dirty = True


class Robot:
    """One robot's motion state: position, own map, its queue of goal ids, and the planned path."""

    def __init__(self, index: int, xy: np.ndarray, shape: tuple[int, int], *, own_map: bool = True):
        self.index = index
        self.xy = np.asarray(xy, dtype=np.float64).copy()
        self.own_map = np.zeros(shape, dtype=np.uint8) if own_map else None
        self.queue: list[int] = []  # goal (task) ids, first = current goal
        self.path: np.ndarray | None = None  # waypoints [P, 2]; path[0] = where it started
        self.legs: list[list[float]] = []  # the path as Python floats (the motion rule reads these)
        self.leg = 1  # index of the waypoint being driven to
        self.goal_id: int | None = None
        self.planned = True  # False when the last goal it planned for was unreachable
        self.scanned_at: tuple[float, float] | None = None  # the pose of its last scan

    def set_path(self, path: np.ndarray, goal_id: int) -> None:
        self.path, self.legs, self.leg, self.goal_id = path, path.tolist(), 1, goal_id

    def clear_path(self) -> None:
        self.path = None
        self.legs = []
        self.leg = 1
        self.goal_id = None


class Motion:
    """The motion rule (module docstring): path following at speed, the collision test, re-planning.

    ``planner``: a :class:`~genexplore.mission.plugins.Planner` (``update``, ``plan``,
    ``offsets``), brought up to the team map before it plans."""

    def __init__(self, world: World, team_map: TeamMap, planner: Any, *, speed_mps: float, dt_s: float,
                 reach_m: float):
        self.world, self.map, self.planner = world, team_map, planner
        self.step_m = speed_mps * dt_s
        self.reach_m = float(reach_m)
        self.res = world.resolution_m
        self.origin = world.origin_m

    def refresh_planner(self) -> None:
        """Give the planner the team map if it changed since the planner last saw it."""
        if self.map.dirty:
            self.planner.update(self.map.cells)
            self.map.dirty = False

    def ensure_path(self, robot: Robot, goals: Mapping[int, Any]) -> None:
        """Plan to the first reachable goal of the robot's queue (dropping unreachable ones)."""
        while robot.path is None and robot.queue:
            goal_id = robot.queue[0]
            goal = goals.get(goal_id)
            path = None
            if goal is not None:
                self.refresh_planner()
                path = self.planner.plan(robot.xy, goal)
            robot.planned = path is not None
            if path is None:
                robot.queue.pop(0)
                continue
            robot.set_path(path, goal_id)

    def free_segment(self, a, b) -> bool:
        """True when the straight move a -> b stays on the map and out of truly occupied cells."""
        return not segment_hits(self.world.occupied, a[0], a[1], b[0], b[1], self.origin[0], self.origin[1],
                                self.res, -1, -1, True)

    def move(self, robot: Robot, goals: Mapping[int, Any]) -> None:
        """Drive ``robot`` one step (``speed_mps * dt_s``) toward the goals of its queue."""
        budget = self.step_m
        x, y = float(robot.xy[0]), float(robot.xy[1])
        moved = False
        while budget > 1e-12:
            if robot.path is None:
                if moved:  # plan from where it stands now
                    robot.xy = np.array([x, y])
                    moved = False
                self.ensure_path(robot, goals)
                if robot.path is None:
                    break
            tx, ty = robot.legs[robot.leg]
            dx, dy = tx - x, ty - y
            dist = math.hypot(dx, dy)
            step = min(dist, budget)
            f = step / dist if dist > 0 else 0.0
            nx, ny = x + dx * f, y + dy * f
            if not self.free_segment((x, y), (nx, ny)):
                robot.clear_path()  # refuse the move; re-plan next step on the fresher map
                break
            x, y = nx, ny
            moved = True
            budget -= step
            if step >= dist - 1e-12:
                robot.leg += 1
                if robot.leg >= len(robot.legs):  # reached the goal
                    robot.queue.pop(0)
                    robot.clear_path()
            if robot.goal_id is not None:
                goal = goals.get(robot.goal_id)
                if goal is not None and math.hypot(goal[0] - x, goal[1] - y) <= self.reach_m:
                    robot.queue.pop(0)
                    robot.clear_path()
        if moved:
            robot.xy = np.array([x, y])

    def check_paths(self, robots: Sequence[Robot]) -> list[Robot]:
        """Drop the path of every robot whose rest of path a newly seen obstacle cuts; returns them.

        The planner's footprint of an obstacle (its ``offsets``: for the grid planner, a cell is
        blocked when its centre lies closer than ``robot_radius_m / res + 0.5`` cells, at least
        its 8 neighbours, to an occupied cell's centre) is stamped around the obstacles seen
        since the last check, and the rest of each path is tested at points every quarter cell
        (:func:`~genexplore.robot.planner.polyline_hits`; the robot's own cell never blocks it)."""
        if not self.map.new_occupied:
            return []
        cells = np.concatenate(self.map.new_occupied).astype(np.int64)
        self.map.new_occupied = []
        newly_blocked = np.zeros(self.world.shape, dtype=bool)
        stamp_offsets(newly_blocked, cells[:, 0], cells[:, 1], *self.planner.offsets)
        cut = []
        for robot in robots:
            if robot.path is None:
                continue
            way = np.vstack([robot.xy, robot.path[robot.leg:]])
            if polyline_hits(newly_blocked, way, self.origin[0], self.origin[1], self.res, True, False):
                robot.clear_path()
                cut.append(robot)
        return cut


class Scene:
    """One trial's physical state: world, team map, lidar, planner, robots and the motion rule.

    ``config``: a :class:`~genexplore.mission.config.MissionConfig` (lidar, speed, time step,
    reach radius); ``own_maps``: whether robots keep maps of their own (the mission does)."""

    def __init__(self, world: World, config: Any, starts_m: np.ndarray, planner: Any, *, own_maps: bool = True):
        self.world = world
        self.res, self.origin, self.shape = world.resolution_m, world.origin_m, world.shape
        self.map = TeamMap(world, int(math.ceil(config.lidar.range_m / self.res)) + 2)
        self.lidar = Lidar(config.lidar, self.res, self.origin)
        self.planner = planner
        self.robots = [Robot(i, xy, self.shape, own_map=own_maps) for i, xy in enumerate(starts_m)]
        self.motion = Motion(world, self.map, planner, speed_mps=config.speed_mps, dt_s=config.dt_s,
                             reach_m=config.tasks.reach_radius_m)

    def positions(self) -> np.ndarray:
        return np.stack([r.xy for r in self.robots])

    def explored(self) -> float:
        """The team's known share of the observable cells."""
        return self.map.n_known_observable / self.world.n_observable

    def sense(self) -> int:
        """Every robot that moved since its last scan scans the truth; the team map (and its own
        map) take what it saw.  Returns the number of newly known observable cells."""
        new = 0
        for robot in self.robots:
            pose = (float(robot.xy[0]), float(robot.xy[1]))
            if pose == robot.scanned_at:
                continue
            robot.scanned_at = pose
            maps = (self.map.cells,) if robot.own_map is None else (self.map.cells, robot.own_map)
            n = self.lidar.scan(self.world.cells, pose[0], pose[1], *maps, count_within=self.world.observable)
            self.map.note_scan(robot.xy, n)
            new += n
        return new

    def move(self, goals: Mapping[int, Any]) -> None:
        """Every robot drives one step toward the goals of its queue (:meth:`Motion.move`)."""
        for robot in self.robots:
            self.motion.move(robot, goals)

    def check_paths(self) -> list[Robot]:
        """:meth:`Motion.check_paths` over the team."""
        return self.motion.check_paths(self.robots)
