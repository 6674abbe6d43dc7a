"""The simulation loop of one trial: sense, predict, update the uncertainty, allocate, move, log.

Every ``dt_s`` the robots move along their planned paths and scan; every
``prediction_period_s`` the predictor completes the team map, the uncertainty signal folds the
prediction in, the task pool and rewards are updated, ACBBA re-allocates, and a row is logged.
Each part is one method of :class:`Simulation`; each method's CPU time is added to one entry of
``Simulation.timing`` by :meth:`Simulation._timed`, the only place that reads the clock for them.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any, Iterator

import numpy as np

from genexplore.mission.config import MissionConfig
from genexplore.mission.log import TrialLog, TrialRecorder
from genexplore.robot.lidar import Lidar
from genexplore.robot.planner import polyline_hits, segment_hits, stamp_offsets
from genexplore.uncertainty.signals import make_signal
from genexplore.world.grid import OCCUPIED, UNKNOWN, OccupancyGrid, observable_mask

TIMED_PARTS = ("predict", "entropy", "tasks", "reward", "allocate", "motion", "scan", "metrics", "scoring")

#: The cell size (m) of the search behind the travel times ACBBA prices, on maps with finer
#: cells (:meth:`genexplore.robot.planner.GridPlanner.travel_time_s`; the paths are still planned on
#: the map's own cells): a 0.1 m floor plan then costs the allocator what the same floor at the
#: towns' 0.5 m does, and a town's travel times stay those of its own cells.  A module constant
#: rather than a config field, so that configs, trial logs and experiment folders stay as they were.
TRAVEL_CELL_M = 0.5

#: Signals whose value depends on the whole stream of predictions (the others are functions of
#: the latest step, computed when they are scored).
STATEFUL_SIGNALS = ("paper", "stream")


class Robot:
    """One robot's motion state: position, its queue of task ids, and the planned path."""

    def __init__(self, index: int, xy: np.ndarray, shape: tuple[int, int]):
        self.index = index
        self.xy = np.asarray(xy, dtype=np.float64).copy()
        self.own_map = np.zeros(shape, dtype=np.uint8)
        self.queue: list[int] = []  # task ids of the current ACBBA path, first = current goal
        self.path: np.ndarray | None = None  # waypoints [P, 2]; path[0] = where it started
        self.leg = 1  # index of the waypoint being driven to
        self.goal_id: int | None = None

    def clear_path(self) -> None:
        self.path = None
        self.leg = 1
        self.goal_id = None


class _World:
    """The ground truth and what is derived from it once per trial (never shown to the team).

    Cells UNKNOWN in the truth (a ROS map's unmapped surroundings) are outside the world: the
    simulation treats them as walls (the lidar stops at them, no robot enters them) and no
    metric counts them (:func:`observable_mask` of the original truth already leaves them
    out; ``inside`` restricts the all-cells accuracies).  A truth without unknown cells is used
    as it is (``inside`` is None), so its trial is unchanged.
    """

    def __init__(self, truth: OccupancyGrid):
        self.resolution_m = truth.resolution_m
        self.origin_m = truth.origin_m
        self.shape = truth.shape
        outside = truth.cells == UNKNOWN
        self.inside: np.ndarray | None = ~outside if outside.any() else None
        cells = np.where(outside, OCCUPIED, truth.cells).astype(np.uint8) if self.inside is not None else truth.cells
        self.cells = np.ascontiguousarray(cells)
        self.occupied = self.cells == OCCUPIED
        self.observable = observable_mask(truth)
        self.n_observable = max(int(self.observable.sum()), 1)


class _TeamMap:
    """The team's fused map and the bookkeeping of what changed in it since it was last read."""

    def __init__(self, world: _World, scan_reach_cells: int):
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


class Simulation:
    """The state of one running trial; :meth:`run` plays it to the end."""

    def __init__(self, truth: OccupancyGrid, config: MissionConfig, predictor: Any, starts_m: np.ndarray,
                 town_meta: dict | None, streams: list[np.random.Generator]):
        from genexplore.allocation.acbba import Team
        from genexplore.allocation.rewards import make_reward
        from genexplore.allocation.tasks import TaskPool
        from genexplore.robot.planner import GridPlanner

        self.cfg = config
        self.predictor = predictor
        self.rng_tasks, self.rng_net, self.rng_pred = streams
        self.world = _World(truth)
        self.res, self.origin, self.shape = self.world.resolution_m, self.world.origin_m, self.world.shape
        self.map = _TeamMap(self.world, int(math.ceil(config.lidar.range_m / self.res)) + 2)
        self.lidar = Lidar(config.lidar, self.res, self.origin)
        self.reach_m = float(config.tasks.reach_radius_m)
        self.planner = GridPlanner(self.res, robot_radius_m=config.robot_radius_m, origin_m=self.origin,
                                   goal_tolerance_m=self.reach_m, travel_cell_m=TRAVEL_CELL_M)
        # the signal that drives the reward and the uncertainty tasks, and shadows of the other
        # stateful signals, fed the same predictions, so all can be scored at the snapshots
        self.entropy = make_signal(None, self.shape, config.entropy)
        self.shadows = {name: make_signal(name, self.shape, config.entropy)
                        for name in config.scored_signals
                        if name != config.entropy.signal and name in STATEFUL_SIGNALS}
        self.pool = TaskPool(self.map.grid, config.tasks, self.rng_tasks)
        self.reward_fn = make_reward(config.reward, offer={
            "range_m": config.lidar.range_m, "n_rays": config.lidar.n_rays,
            "fallback_weight": config.reward_fallback_weight})
        self.robots = [Robot(i, xy, self.shape) for i, xy in enumerate(starts_m)]
        self.starts_m = np.asarray(starts_m, dtype=np.float64)
        self.predictions: np.ndarray | None = None  # latest predicted maps [K, H, W]
        self.prediction: np.ndarray | None = None  # their mean occupancy probability [H, W]
        self.visited: list[np.ndarray] = []  # robot positions since the last task update
        self.tasks_by_id: dict[int, np.ndarray] = {}  # task id -> position (m), set by allocate
        self.team = Team(self._position_map(), config.acbba, config.network, self.rng_net,
                         travel_time=self._travel_time)
        self.town_meta = town_meta
        self.n_messages = 0
        self.converged = True
        self.timing = dict.fromkeys(TIMED_PARTS, 0.0)

    # -- bookkeeping ------------------------------------------------------------------------
    @contextlib.contextmanager
    def _timed(self, part: str) -> Iterator[None]:
        t0 = time.process_time()
        try:
            yield
        finally:
            self.timing[part] += time.process_time() - t0

    @property
    def team_map(self) -> np.ndarray:
        return self.map.cells

    def positions(self) -> np.ndarray:
        return np.stack([r.xy for r in self.robots])

    def _position_map(self) -> dict[int, tuple[float, float]]:
        return {r.index: (float(r.xy[0]), float(r.xy[1])) for r in self.robots}

    def explored(self) -> float:
        return self.map.n_known_observable / self.world.n_observable

    def _travel_time(self, agent_id: int, from_xy: np.ndarray, to_xy: np.ndarray) -> np.ndarray:
        """Robot -> tasks: geodesic on the known map; task -> tasks: straight line."""
        from_xy = np.asarray(from_xy, dtype=np.float64).reshape(2)
        to_xy = np.asarray(to_xy, dtype=np.float64).reshape(-1, 2)
        at = self.robots[agent_id].xy
        if self.cfg.travel == "geodesic" and from_xy[0] == at[0] and from_xy[1] == at[1]:
            self._refresh_planner()
            return self.planner.travel_time_s(from_xy, to_xy, self.cfg.speed_mps)
        return np.hypot(to_xy[:, 0] - from_xy[0], to_xy[:, 1] - from_xy[1]) / self.cfg.speed_mps

    def _refresh_planner(self) -> None:
        if self.map.dirty:
            self.planner.update(self.map.cells)
            self.map.dirty = False

    # -- the parts of one step --------------------------------------------------------------
    def sense(self) -> None:
        """Every robot scans the truth; the team map and its own map take what it saw."""
        with self._timed("scan"):
            for robot in self.robots:
                new = self.lidar.scan(self.world.cells, robot.xy[0], robot.xy[1], self.map.cells,
                                      robot.own_map, count_within=self.world.observable)
                self.map.note_scan(robot.xy, new)

    def predict(self) -> None:
        """The predictor completes the team map (``n_samples`` maps)."""
        with self._timed("predict"):
            if self.cfg.augment:
                from genexplore.predictors.augment import predict_augmented

                preds = predict_augmented(self.predictor, self.map.grid, generator=self.rng_pred)
            else:
                preds = self.predictor.predict(self.map.grid, n_samples=self.cfg.n_samples,
                                               generator=self.rng_pred)
        self.predictions = preds
        self.prediction = preds[0] if len(preds) == 1 else preds.mean(axis=0)

    def update_uncertainty(self) -> None:
        """The uncertainty signal takes the latest predictions."""
        with self._timed("entropy"):
            truth = self.world.cells if self.cfg.entropy.signal == "oracle" else None
            self.entropy.update(self.predictions, self.map.cells, truth_cells=truth)
            for signal in self.shadows.values():
                signal.update(self.predictions, self.map.cells)

    def allocate(self) -> None:
        """Update the task pool, price the tasks under the reward, and run ACBBA.

        One team serves the whole mission (warm start): its agents keep what they know of each
        other's bids and their cached travel times, and an allocation whose inputs did not
        change sends nothing and gives the same paths.  The robots' current positions go to
        the team before each run: with ``network.range_m`` they decide who can hear whom
        (messages are relayed through teammates), so a team that splits allocates within each
        group."""
        from genexplore.allocation.acbba import Task

        with self._timed("tasks"):
            passed = np.concatenate([self.positions(), *self.visited]) if self.visited else self.positions()
            self.visited = []
            uncertainty = self.entropy.entropy if self.cfg.tasks.uncertainty_tasks else None
            self.pool.update(self.map.cells, passed, uncertainty)
        with self._timed("reward"):
            ids = np.asarray(self.pool.ids, dtype=np.int64)
            pos = np.asarray(self.pool.positions_m(), dtype=np.float64).reshape(-1, 2)
            rewards = np.asarray(self.reward_fn(self.map.grid, self.entropy.entropy, pos), dtype=np.float64)
        with self._timed("allocate"):
            self._refresh_planner()
            self.team.set_positions(self._position_map())
            self.team.set_tasks([Task(int(i), float(p[0]), float(p[1]), float(c))
                                 for i, p, c in zip(ids, pos, rewards)])
            alloc = self.team.run(max_messages=self.cfg.acbba_max_messages)
            self.n_messages += int(alloc.n_messages)
            self.converged = bool(alloc.converged)
            live = set(int(i) for i in ids)
            for robot in self.robots:
                queue = [int(t) for t in alloc.paths.get(robot.index, []) if int(t) in live]
                robot.queue = queue
                if robot.goal_id is None or not queue or queue[0] != robot.goal_id:
                    robot.clear_path()
            self.tasks_by_id = {int(i): p for i, p in zip(ids, pos)}  # the pool changes only here

    def move(self) -> None:
        """Every robot drives ``speed_mps * dt_s`` along its path (``motion`` time)."""
        with self._timed("motion"):
            for robot in self.robots:
                self._move(robot, self.tasks_by_id)

    def check_paths(self) -> None:
        """Re-plan every robot whose remaining path passes too close to a newly seen obstacle.

        The planner's rule (:mod:`genexplore.robot.planner`): a cell is blocked when its centre lies
        closer than ``robot_radius_m / res + 0.5`` cells (at least its 8 neighbours) to an
        occupied cell's centre.  Only the obstacles seen since the last check can newly block a
        path, so their footprints (:func:`genexplore.robot.planner.inflation_offsets`) are stamped
        into a mask that is tested at points sampled every quarter cell along the rest of each
        path; this avoids rebuilding the planner's obstacle map every step.
        """
        with self._timed("motion"):
            if not self.map.new_occupied:
                return
            cells = np.concatenate(self.map.new_occupied).astype(np.int64)
            self.map.new_occupied = []
            newly_blocked = np.zeros(self.shape, dtype=bool)
            stamp_offsets(newly_blocked, cells[:, 0], cells[:, 1], *self.planner.offsets)
            for robot in self.robots:
                if robot.path is None:
                    continue
                way = np.vstack([robot.xy, robot.path[robot.leg:]])
                if polyline_hits(newly_blocked, way, self.origin[0], self.origin[1], self.res, True, False):
                    robot.clear_path()

    def metrics(self) -> dict[str, float]:
        from genexplore.world.metrics import exploration_metrics

        with self._timed("metrics"):
            # the "all cells" figures count only the cells inside the world when some are outside
            return exploration_metrics(self.map.cells, self.world.cells, self.world.observable, self.prediction,
                                       inside=self.world.inside)

    # -- motion -----------------------------------------------------------------------------
    def _ensure_path(self, robot: Robot, tasks: dict[int, np.ndarray]) -> None:
        """Plan to the first reachable task of the robot's queue (dropping unreachable ones)."""
        while robot.path is None and robot.queue:
            goal_id = robot.queue[0]
            goal = tasks.get(goal_id)
            path = None
            if goal is not None:
                self._refresh_planner()
                path = self.planner.plan(robot.xy, goal)
            if path is None:
                robot.queue.pop(0)
                continue
            robot.path, robot.leg, robot.goal_id = path, 1, goal_id

    def _free_segment(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True when the straight move a -> b stays on the map and out of truly occupied cells."""
        return not segment_hits(self.world.occupied, a[0], a[1], b[0], b[1], self.origin[0], self.origin[1],
                                self.res, -1, -1, True)

    def _move(self, robot: Robot, tasks: dict[int, np.ndarray]) -> None:
        budget = self.cfg.speed_mps * self.cfg.dt_s
        while budget > 1e-12:
            self._ensure_path(robot, tasks)
            if robot.path is None:
                return
            target = robot.path[robot.leg]
            delta = target - robot.xy
            dist = math.hypot(delta[0], delta[1])
            step = min(dist, budget)
            new_xy = robot.xy + (delta * (step / dist) if dist > 0 else 0.0)
            if not self._free_segment(robot.xy, new_xy):
                robot.clear_path()  # refuse the move; re-plan next step on the fresher map
                return
            robot.xy = new_xy
            budget -= step
            if step >= dist - 1e-12:
                robot.leg += 1
                if robot.leg >= len(robot.path):  # reached the task
                    robot.queue.pop(0)
                    robot.clear_path()
            goal = tasks.get(robot.goal_id) if robot.goal_id is not None else None
            if goal is not None and math.hypot(goal[0] - robot.xy[0], goal[1] - robot.xy[1]) <= self.reach_m:
                robot.queue.pop(0)
                robot.clear_path()

    # -- the whole trial --------------------------------------------------------------------
    def _replan_cycle(self) -> None:
        self.predict()
        self.update_uncertainty()
        self.allocate()

    def scored_signals(self) -> dict[str, np.ndarray]:
        """Every signal of ``scored_signals`` on the latest predictions, as ``signal/<name>``
        float32 arrays (the oracle reads the truth: it is the upper bound, never a driver).

        ``samples`` uses the K predictions of this step when there are several, else the 8
        flips and rotations of the map (test-time augmentation) when the predictor can batch
        them; it is left out for a predictor that can do neither."""
        out: dict[str, np.ndarray] = {}
        with self._timed("scoring"):
            for name in self.cfg.scored_signals:
                if name == self.cfg.entropy.signal:
                    field = self.entropy.entropy
                elif name in self.shadows:
                    field = self.shadows[name].entropy
                else:
                    preds = self.predictions
                    if name == "samples" and len(preds) == 1:
                        preds = self._augmented_predictions()
                        if preds is None:
                            continue
                    signal = make_signal(name, self.shape, self.cfg.entropy)
                    signal.update(preds, self.map.cells,
                                  truth_cells=self.world.cells if name == "oracle" else None)
                    field = signal.entropy
                out[f"signal/{name}"] = np.asarray(field, dtype=np.float32)
        return out

    def _augmented_predictions(self) -> np.ndarray | None:
        if self.shape[0] != self.shape[1] or not hasattr(self.predictor, "predict_many"):
            return None
        from genexplore.predictors.augment import predict_augmented

        # a generator of its own: scoring must not move the trial's predictor stream
        return predict_augmented(self.predictor, self.map.grid, generator=np.random.default_rng(0))

    def _log(self, recorder: TrialRecorder, t_s: float, step: int) -> float:
        m = self.metrics()
        extra = self.scored_signals() if recorder.snapshot_due(m["explored"]) else None
        recorder.record(t_s, step, m, positions_m=self.positions(), team_map=self.map.cells,
                        entropy=self.entropy.entropy, prediction=self.prediction,
                        tasks_m=np.asarray(self.pool.positions_m(), dtype=np.float64).reshape(-1, 2),
                        n_messages=self.n_messages, converged=self.converged, extra_snapshot=extra)
        return m["explored"]

    def run(self, progress: bool = False) -> TrialLog:
        cfg = self.cfg
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        recorder = TrialRecorder(cfg, self.positions())
        reason = "time_cap"

        self.sense()
        self._replan_cycle()
        self._log(recorder, 0.0, 0)

        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.max_steps, desc=f"trial ({cfg.reward})", unit="step", leave=False)
        try:
            for step in range(1, cfg.max_steps + 1):
                t_s = step * cfg.dt_s
                self.move()
                self.sense()
                self.check_paths()
                recorder.step(t_s, self.positions())
                self.visited.append(recorder.trajectory[-1])
                if bar is not None:
                    bar.update(1)
                done = self.explored() >= cfg.stop_coverage - 1e-12
                if step % cfg.steps_per_prediction == 0 or done or step == cfg.max_steps:
                    self._replan_cycle()
                    self._log(recorder, t_s, step)
                    if done:
                        reason = "coverage"
                        break
                    if len(self.pool.ids) == 0 and all(not r.queue for r in self.robots):
                        reason = "no_tasks"
                        break
        finally:
            if bar is not None:
                bar.close()

        meta = {
            "resolution_m": self.res,
            "origin_m": list(self.origin),
            "shape": list(self.shape),
            "starts_m": self.starts_m.tolist(),
            "n_observable": int(self.world.observable.sum()),
            "end_reason": reason,
            "predictor": getattr(self.predictor, "name", type(self.predictor).__name__),
            "town": self.town_meta,
            "timing_s": {"wall": time.perf_counter() - wall0, "cpu": time.process_time() - cpu0, **self.timing},
        }
        if self.world.inside is not None:  # only then, so a map without any keeps its log as it was
            meta["n_outside"] = int((~self.world.inside).sum())
        return recorder.finish(truth=self.world.cells, team_map=self.map.cells, entropy=self.entropy.entropy,
                               meta=meta)
