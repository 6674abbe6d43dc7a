"""The simulation loop of one trial: sense, predict, update the uncertainty, allocate, move, log.

Every ``dt_s`` the robots move along their planned paths and scan; every
``prediction_period_s`` the predictor completes the team map, the uncertainty signal folds the
prediction in, the task pool and rewards are updated, the allocator (ACBBA by default)
re-allocates, and a row is logged.  Each part is one method of :class:`Simulation`; each
method's CPU time is added to one entry of ``Simulation.timing`` by :meth:`Simulation._timed`,
the only place that reads the clock for them.

The world, the team map, the robots and the rule they move by are
:mod:`genexplore.mission.world`'s (shared with the learning environment); the allocator and the
planner are plug-ins (:mod:`genexplore.mission.plugins`), injected as constructor arguments.
"""

from __future__ import annotations

import contextlib
import time
from typing import Any, Iterator, Sequence

import numpy as np

from genexplore.mission.config import MissionConfig
from genexplore.mission.log import TrialLog, TrialRecorder
from genexplore.mission.plugins import (
    DEFAULT_ALLOCATOR,
    DEFAULT_PLANNER,
    TRAVEL_CELL_M,
    AllocationRequest,
    AllocatorSetup,
    make_allocator,
    make_planner,
)
from genexplore.mission.world import Robot, Scene, TeamMap, World
from genexplore.uncertainty.signals import make_signal
from genexplore.world.grid import OccupancyGrid

__all__ = ["STATEFUL_SIGNALS", "TIMED_PARTS", "TRAVEL_CELL_M", "Robot", "Simulation", "TeamMap", "World"]

TIMED_PARTS = ("predict", "entropy", "tasks", "reward", "allocate", "motion", "scan", "metrics", "scoring")

#: Signals whose value depends on the whole stream of predictions (the others are functions of
#: the latest step, computed when they are scored).
STATEFUL_SIGNALS = ("paper", "stream")


class Simulation:
    """The state of one running trial; :meth:`run` plays it to the end.

    ``streams``: the (tasks, network, predictor) generators
    (:attr:`genexplore.mission.world.MissionStreams.simulation`).  ``allocator`` and ``planner``:
    the plug-ins (:mod:`genexplore.mission.plugins`): None for the defaults (ACBBA, the grid
    planner), a registered name, a factory or an object.  The world, team map, lidar, robots and
    motion rule are a :class:`~genexplore.mission.world.Scene` (:attr:`scene`)."""

    def __init__(self, truth: OccupancyGrid, config: MissionConfig, predictor: Any, starts_m: np.ndarray,
                 town_meta: dict | None, streams: Sequence[np.random.Generator], *,
                 allocator: Any = None, planner: Any = None, sampler: Any = None):
        from genexplore.allocation.rewards import make_reward
        from genexplore.allocation.tasks import TaskPool

        self.cfg = config
        self.predictor = predictor
        # MissionConfig.sampler: the predictor whose samples feed the signal (None: the map's)
        if sampler is None and config.sampler:
            from genexplore.predictors import load_predictor

            sampler = load_predictor(config.sampler)
        self.sampler = sampler if config.sampler else None
        # the sampler's switch (MissionConfig.sampler_from_explored, sampler_below_entropy_bits):
        # latched at the first prediction step at which it holds; where it fired (with the
        # confidence switch on, for the log's meta)
        self.sampler_on = False
        self.sampler_started: dict[str, float] | None = None
        self.rng_tasks, self.rng_net, self.rng_pred = streams
        world = World(truth)
        self.scene = Scene(world, config, starts_m, make_planner(planner, config, world))
        self.world, self.map, self.lidar = world, self.scene.map, self.scene.lidar
        self.planner, self.robots, self.motion = self.scene.planner, self.scene.robots, self.scene.motion
        self.res, self.origin, self.shape = world.resolution_m, world.origin_m, world.shape
        self.reach_m = float(config.tasks.reach_radius_m)
        # the signal that drives the reward and the uncertainty tasks, and shadows of the other
        # stateful signals, fed the same predictions, so all can be scored at the snapshots
        self.entropy = make_signal(None, self.shape, config.entropy)
        self.shadows = {name: make_signal(name, self.shape, config.entropy)
                        for name in config.scored_signals
                        if name != config.entropy.signal and name in STATEFUL_SIGNALS}
        self.pool = TaskPool(self.map.grid, config.tasks, self.rng_tasks)
        offer = {"range_m": config.lidar.range_m, "n_rays": config.lidar.n_rays,
                 "fallback_weight": config.reward_fallback_weight}
        self.reward_fn = make_reward(config.reward, offer=offer)
        # the reward while the team is stalled: the same with a raised visible-entropy floor
        # (only rewards that take a floor react; MissionConfig.stall_floor_weight)
        self.stalled_reward_fn = self.reward_fn
        if config.stall_floor_weight > config.reward_fallback_weight:
            self.stalled_reward_fn = make_reward(config.reward, offer={
                **offer, "fallback_weight": config.stall_floor_weight})
        # the stall detector: the last time the team made progress, the known cells then, the
        # tasks reached so far; whether it is stalled now, and the stalls seen (start, end) in s
        self.stall = StallDetector(config.stall_window_s, 1.0 / world.resolution_m ** 2)
        # the task life cycle (MissionConfig.retire_tasks): goals a robot cannot finish are retired
        self.lifecycle = TaskLifecycle(config.retire_travel_factor, config.retire_min_s) \
            if config.retire_tasks else None
        if self.lifecycle is not None:
            self.pool.enable_retirement(config.retire_radius_m, max(1, int(round(1.0 / world.resolution_m ** 2))),
                                        reached=config.retire_reached)
        # unknown cells whose uncertainty no scan can resolve (MissionConfig.resolvable_only)
        self.unresolvable = np.zeros(self.shape, dtype=bool)
        self._enclosed: np.ndarray | None = None  # enclosed unknown cells of this cycle's map
        self.t_s = 0.0
        self.starts_m = np.asarray(starts_m, dtype=np.float64)
        self.predictions: np.ndarray | None = None  # latest predicted maps [K, H, W]
        self.prediction: np.ndarray | None = None  # their mean occupancy probability [H, W]
        self.visited: list[np.ndarray] = []  # robot positions since the last task update
        self.tasks_by_id: dict[int, np.ndarray] = {}  # task id -> position (m), set by allocate
        setup = AllocatorSetup(config, self.rng_net, self.positions(), self._travel_time)
        self.allocator = make_allocator(config.allocator if allocator is None else allocator, setup)
        # a plug-in other than the default is named in the log's meta (the default adds nothing,
        # so logs of default trials stay as they were)
        self.plugins = {k: v for k, v in (("allocator", _label(allocator, DEFAULT_ALLOCATOR)),
                                          ("planner", _label(planner, DEFAULT_PLANNER))) if v is not None}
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

    @property
    def team(self) -> Any:
        """The ACBBA team of the default allocator (None with another allocator)."""
        return getattr(self.allocator, "team", None)

    def positions(self) -> np.ndarray:
        return self.scene.positions()

    def explored(self) -> float:
        return self.scene.explored()

    def _travel_time(self, agent_id: int, from_xy: np.ndarray, to_xy: np.ndarray) -> np.ndarray:
        """Robot -> tasks: geodesic on the known map; task -> tasks: straight line."""
        from_xy = np.asarray(from_xy, dtype=np.float64).reshape(2)
        to_xy = np.asarray(to_xy, dtype=np.float64).reshape(-1, 2)
        at = self.robots[agent_id].xy
        if self.cfg.travel == "geodesic" and from_xy[0] == at[0] and from_xy[1] == at[1]:
            self.motion.refresh_planner()
            return self.planner.travel_time_s(from_xy, to_xy, self.cfg.speed_mps)
        return np.hypot(to_xy[:, 0] - from_xy[0], to_xy[:, 1] - from_xy[1]) / self.cfg.speed_mps

    # -- the parts of one step --------------------------------------------------------------
    def sense(self) -> None:
        """Every robot scans the truth; the team map and its own map take what it saw
        (:meth:`genexplore.mission.world.Scene.sense`: a robot standing where it last scanned is skipped)."""
        with self._timed("scan"):
            self.scene.sense()

    def predict(self) -> None:
        """The predictor completes the team map (``n_samples`` maps, their mean is the predicted
        map); with a sampler (:attr:`MissionConfig.sampler`) running, its samples are what the
        uncertainty signal reads."""
        with self._timed("predict"):
            if self.cfg.augment:
                from genexplore.predictors.augment import predict_augmented

                preds = predict_augmented(self.predictor, self.map.grid, generator=self.rng_pred)
            else:
                preds = self.predictor.predict(self.map.grid, n_samples=self.cfg.n_samples,
                                               generator=self.rng_pred)
            self.prediction = preds[0] if len(preds) == 1 else preds.mean(axis=0)
            if self.sampler is not None and self._sampler_switch():
                preds = self.sampler.predict(self.map.grid, n_samples=self.cfg.sampler_samples,
                                             generator=self.rng_pred)
        self.predictions = preds  # what the signal reads: the sampler's samples when it ran

    def _sampler_switch(self) -> bool:
        """Whether the sampler feeds the signal from this step on: the team has explored
        ``sampler_from_explored`` of the map and, with ``sampler_below_entropy_bits`` > 0, the
        mean binary entropy of :attr:`prediction` over the unknown cells is below it.  The
        confidence switch is latched (:class:`~genexplore.mission.config.MissionConfig`); the
        entropy is computed only until it fires, on the unknown cells only."""
        cfg = self.cfg
        if self.sampler_on or cfg.sampler_below_entropy_bits <= 0:
            return self.sampler_on or self.explored() >= cfg.sampler_from_explored
        explored = self.explored()
        if explored < cfg.sampler_from_explored:
            return False
        from genexplore.uncertainty.signals import binary_entropy_bits
        from genexplore.world.grid import UNKNOWN

        unknown = self.map.cells == UNKNOWN
        mean_bits = float(binary_entropy_bits(self.prediction[unknown]).mean()) if unknown.any() else 0.0
        if mean_bits >= cfg.sampler_below_entropy_bits:
            return False
        self.sampler_on = True
        self.sampler_started = {"t_s": float(self.t_s), "explored": float(explored),
                                "mean_entropy_bits": mean_bits}
        return True

    def update_uncertainty(self) -> None:
        """The uncertainty signal takes the latest predictions."""
        with self._timed("entropy"):
            truth = self.world.cells if self.cfg.entropy.signal == "oracle" else None
            self.entropy.update(self.predictions, self.map.cells, truth_cells=truth)
            for signal in self.shadows.values():
                signal.update(self.predictions, self.map.cells)

    def allocate(self) -> None:
        """Update the task pool, price the tasks under the reward, and run the allocator.

        The default allocator (ACBBA) serves the whole mission with one team (warm start): its
        agents keep what they know of each other's bids and their cached travel times, and an
        allocation whose inputs did not change sends nothing and gives the same paths.  The
        robots' current positions go to the team before each run: with ``network.range_m`` they
        decide who can hear whom (messages are relayed through teammates), so a team that
        splits allocates within each group.  A robot keeps its path while the first task of
        its new queue is the goal it drives to."""
        with self._timed("tasks"):
            passed = np.concatenate([self.positions(), *self.visited]) if self.visited else self.positions()
            self.visited = []
            signal = self.resolvable_uncertainty(passed)
            uncertainty = signal if self.cfg.tasks.uncertainty_tasks else None
            reached_before = self.pool.removal_counts["reached"]
            self.pool.update(self.map.cells, passed, uncertainty, enclosed=self._enclosed)
            self.stall.update(self.t_s, int(np.count_nonzero(self.map.cells)),
                              self.pool.removal_counts["reached"] > reached_before, self._has_frontier())
        with self._timed("reward"):
            ids = np.asarray(self.pool.ids, dtype=np.int64)
            pos = np.asarray(self.pool.positions_m(), dtype=np.float64).reshape(-1, 2)
            reward_fn = self.stalled_reward_fn if self.stall.stalled else self.reward_fn
            if getattr(reward_fn, "needs_samples", False):  # the joint box reward reads the K samples
                rewards = np.asarray(reward_fn(self.map.grid, signal, pos, samples=self.predictions),
                                     dtype=np.float64)
            else:
                rewards = np.asarray(reward_fn(self.map.grid, signal, pos), dtype=np.float64)
        if self.lifecycle is not None:
            with self._timed("tasks"):
                ids, pos, rewards = self._retire_stale_goals(ids, pos, rewards)
        with self._timed("allocate"):
            self.motion.refresh_planner()
            answer = self.allocator.allocate(AllocationRequest(
                team_map=self.map.grid, positions_m=self.positions(), task_ids=ids, tasks_m=pos, rewards=rewards,
                pool=self.pool, uncertainty=signal, travel_time=self._travel_time, goals=self._goals(ids)))
            self.n_messages += int(answer.n_messages)
            self.converged = bool(answer.converged)
            live = set(int(i) for i in ids)
            for robot in self.robots:
                queue = [int(t) for t in answer.queues.get(robot.index, []) if int(t) in live]
                robot.queue = queue
                if robot.goal_id is None or not queue or queue[0] != robot.goal_id:
                    robot.clear_path()
            self.tasks_by_id = {int(i): p for i, p in zip(ids, pos)}  # the pool changes only here
        if self.lifecycle is not None:
            with self._timed("tasks"):
                self._watch_goals(ids, pos, rewards)

    # -- the task life cycle and goal hysteresis (MissionConfig.retire_tasks, goal_margin) --------
    def _goals(self, ids: np.ndarray) -> dict[int, int]:
        """Each robot's current goal (the first task of its queue), among the live ``ids``."""
        live = set(int(i) for i in ids)
        return {r.index: int(r.queue[0]) for r in self.robots if r.queue and int(r.queue[0]) in live}

    def _retire_stale_goals(self, ids: np.ndarray, pos: np.ndarray,
                            rewards: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Retire the goals :class:`TaskLifecycle` gives up on (from the pool, which then
        proposes nothing in their areas until the map there changes) and return the tasks left."""
        where = {int(i): k for k, i in enumerate(ids)}
        distances = {r.index: float(np.hypot(*(pos[where[g]] - r.xy))) for r in self.robots
                     if (g := self.lifecycle.watching(r.index)) is not None and g in where}
        stale = self.lifecycle.stale(self.t_s, {int(i): float(c) for i, c in zip(ids, rewards)}, distances)
        if not stale:
            return ids, pos, rewards
        self.pool.retire(stale, self.map.cells)
        keep = ~np.isin(ids, np.asarray(stale, dtype=np.int64))
        return ids[keep], pos[keep], rewards[keep]

    def _watch_goals(self, ids: np.ndarray, pos: np.ndarray, rewards: np.ndarray) -> None:
        """Watch the goal the allocator just gave each robot (the first task of its queue): a
        new goal starts its clock, with its travel time and reward now; the same goal as
        before keeps its clock, even if the robot dropped it in between (a goal its planner
        cannot reach is dropped and given again every period: the clock must run on)."""
        where = {int(i): k for k, i in enumerate(ids)}
        for robot in self.robots:
            goal = int(robot.queue[0]) if robot.queue and int(robot.queue[0]) in where else None
            if goal is None:
                self.lifecycle.forget(robot.index)
            elif self.lifecycle.watching(robot.index) != goal:
                k = where[goal]
                travel_s = float(self._travel_time(robot.index, robot.xy, pos[k][None, :])[0])
                self.lifecycle.watch(robot.index, goal, self.t_s, travel_s, float(rewards[k]),
                                     float(np.hypot(*(pos[k] - robot.xy))))

    def resolvable_uncertainty(self, scan_points_m: np.ndarray) -> np.ndarray:
        """The signal's field with the cells no scan can resolve set to 0, when
        ``resolvable_only`` (else the field itself): unknown cells the rays of a scan from one
        of ``scan_points_m`` (the places the robots passed since the last allocation) missed
        although nothing hides them (:func:`genexplore.robot.lidar.missed_unknown`; marks
        accumulate over the trial), and enclosed unknown cells (inside walls or buildings whose
        outline is seen: :func:`genexplore.allocation.clusters.enclosed_unknown_mask`).  Their
        uncertainty would otherwise draw the reward and the uncertainty tasks to places where
        looking again shows nothing new: on floor plans, thin unknown strips inside walls."""
        field = self.entropy.entropy
        self._enclosed = None
        if not self.cfg.resolvable_only:
            return field
        from genexplore.allocation.clusters import enclosed_unknown_mask
        from genexplore.robot.lidar import missed_unknown

        pts = np.asarray(scan_points_m, dtype=np.float64).reshape(-1, 2)
        missed_unknown(self.map.cells, (pts[:, 1] - self.origin[1]) / self.res, (pts[:, 0] - self.origin[0]) / self.res,
                       self.lidar.range_cells, out=self.unresolvable)
        self._enclosed = enclosed_unknown_mask(self.map.cells)  # the task pool's update reuses it
        hidden = self.unresolvable | self._enclosed
        return np.where(hidden, 0.0, field).astype(field.dtype, copy=False) if hidden.any() else field

    def _has_frontier(self) -> bool:
        """Whether the team map has a frontier cluster the task pool would propose a task at."""
        from genexplore.allocation.clusters import frontier_clusters

        if self.pool.frontier_sites is not None:  # the update just labelled this map's frontier
            return bool(self.pool.frontier_sites)
        return bool(frontier_clusters(self.map.cells, self.cfg.tasks.min_frontier_cells))

    def move(self) -> None:
        """Every robot drives ``speed_mps * dt_s`` along its path (``motion`` time; the rule is
        :class:`genexplore.mission.world.Motion`)."""
        with self._timed("motion"):
            self.scene.move(self.tasks_by_id)

    def check_paths(self) -> None:
        """Drop every path a newly seen obstacle cuts (:meth:`genexplore.mission.world.Motion.check_paths`);
        the robot re-plans when it next moves."""
        with self._timed("motion"):
            self.scene.check_paths()

    def metrics(self) -> dict[str, float]:
        from genexplore.world.metrics import exploration_metrics

        with self._timed("metrics"):
            # the "all cells" figures count only the cells inside the world when some are outside
            return exploration_metrics(self.map.cells, self.world.cells, self.world.observable, self.prediction,
                                       inside=self.world.inside)

    def _free_segment(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True when the straight move a -> b stays on the map and out of truly occupied cells."""
        return self.motion.free_segment(a, b)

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
                    if name == "oracle":  # the error of the predicted map, whatever fed the signal
                        preds = self.prediction[None]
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
                        n_messages=self.n_messages, converged=self.converged, stalled=self.stall.stalled,
                        extra_snapshot=extra)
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
                self.t_s = t_s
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
        meta.update(self.plugins)
        if self.sampler is not None and self.cfg.sampler_below_entropy_bits > 0:
            # only then, so the logs of every other setting stay as they were; None: never fired
            meta["sampler_started"] = self.sampler_started
        meta["stalls_s"] = [[round(a, 6), round(b, 6)] for a, b in self.stall.closed(self.t_s)]
        if self.lifecycle is not None:  # only then, so the paper's settings keep their meta
            meta["tasks_retired"] = {"goal_timeout": int(self.pool.removal_counts["retired"]),
                                     "areas_reopened": int(self.pool.n_reopened)}
        return recorder.finish(truth=self.world.cells, team_map=self.map.cells, entropy=self.entropy.entropy,
                               meta=meta)


class StallDetector:
    """Whether the team is stalled: for ``window_s`` it has neither newly known ``min_new_cells``
    cells in one allocation period nor reached a task, while a frontier remains
    (:data:`genexplore.mission.config.DEFAULT_STALL_WINDOW_S` says why).  Only the team's own
    knowledge is used (its map and its tasks), never the truth."""

    def __init__(self, window_s: float, min_new_cells: float):
        self.window_s = float(window_s)
        self.min_new_cells = float(min_new_cells)
        self.last_progress_s = 0.0
        self.known = -1
        self.stalled = False
        self.stalls: list[list[float]] = []  # [start_s, end_s or nan while open]

    def update(self, t_s: float, n_known: int, reached_a_task: bool, has_frontier: bool) -> bool:
        """Take one allocation period's state; returns whether the team is stalled now."""
        progress = reached_a_task or self.known < 0 or n_known - self.known >= self.min_new_cells
        self.known = n_known
        if progress or not has_frontier:
            self.last_progress_s = t_s
        stalled = t_s - self.last_progress_s >= self.window_s - 1e-9
        if stalled and not self.stalled:
            self.stalls.append([self.last_progress_s, float("nan")])
        elif self.stalled and not stalled:
            self.stalls[-1][1] = t_s
        self.stalled = stalled
        return stalled

    def closed(self, end_s: float) -> list[tuple[float, float]]:
        """Every stall as (start_s, end_s), an open one ending at ``end_s``."""
        return [(a, end_s if b != b else b) for a, b in self.stalls]


class TaskLifecycle:
    """When to give up on a goal: the allocator has given task ``j`` to a robot as its first
    task at every allocation since ``t0`` (s), its travel time to ``j`` was ``T`` (s, geodesic on
    the map of then) and ``j``'s reward was ``c0``; at time ``t`` the goal is *stale* when
    ``t - t0 > max(factor * T, min_s)`` and either its reward now is at least
    ``(1 - REWARD_FALL) * c0`` (it did not fall: nothing the robot did on the way made the place
    less worth visiting) or the robot came no nearer to it (straight line) since the previous
    allocation (a goal the robot's planner cannot reach, the allocator pricing travel on a coarser grid,
    ``TRAVEL_CELL_M``, is dropped by the robot and given back every period while the robot
    stands still, and its reward may fall because teammates see the place).  A goal that was
    unreachable (``T`` infinite) gets only the floor.  A robot given another goal (or none) is
    watched anew; a watch ends when its task leaves the pool (reached, observed, retired).  Only
    the team's own knowledge is used (its map, tasks, rewards and positions)."""

    #: the relative fall of a goal's reward that counts as progress (predictions wobble)
    REWARD_FALL = 0.05

    def __init__(self, factor: float, min_s: float):
        self.factor = float(factor)
        self.min_s = float(min_s)
        # robot -> (task, t0, limit, c0, its distance to the task at the last look)
        self._watch: dict[int, tuple[int, float, float, float, float]] = {}

    def watching(self, robot_index: int) -> int | None:
        """The goal the robot is watched on (None: none)."""
        w = self._watch.get(robot_index)
        return None if w is None else w[0]

    def watch(self, robot_index: int, task_id: int, t_s: float, travel_s: float, reward: float,
              distance_m: float = 0.0) -> None:
        """Start the clock of ``task_id`` as the robot's goal; ``distance_m``: the robot's
        straight-line distance to it now."""
        limit = max(self.factor * travel_s, self.min_s) if np.isfinite(travel_s) else self.min_s
        self._watch[robot_index] = (int(task_id), float(t_s), limit, float(reward), float(distance_m))

    def forget(self, robot_index: int) -> None:
        self._watch.pop(robot_index, None)

    def stale(self, t_s: float, rewards: dict[int, float], distances_m: dict[int, float] | None = None) -> list[int]:
        """The goals (task ids, sorted) to retire now; ``rewards``: task id -> its reward now,
        for every task of the pool (a watched task not in it has left: its watch ends);
        ``distances_m``: robot -> its straight-line distance to its watched goal now (compared
        with the distance at the previous call, or at the watch's start)."""
        out: set[int] = set()
        distances_m = distances_m or {}
        for robot_index in sorted(self._watch):
            task, t0, limit, c0, d0 = self._watch[robot_index]
            if task not in rewards:
                del self._watch[robot_index]
                continue
            held = rewards[task] >= (1.0 - self.REWARD_FALL) * c0
            d = distances_m.get(robot_index, -np.inf)
            approaching = d < d0
            if t_s - t0 > limit and (held or not approaching):
                out.add(task)
                del self._watch[robot_index]
            elif np.isfinite(d):
                self._watch[robot_index] = (task, t0, limit, c0, d)
        return sorted(out)


def _label(plugin: Any, default: str) -> str | None:
    """How the log names a plug-in: None for the default, else its name or its type's name."""
    if plugin is None or plugin == default:
        return None
    if isinstance(plugin, str):
        return plugin
    is_object = not isinstance(plugin, type) and (hasattr(plugin, "allocate") or hasattr(plugin, "plan"))
    kind = type(plugin) if is_object else plugin  # an object: its class; a factory: itself
    return f"{getattr(kind, '__module__', '?')}:{getattr(kind, '__qualname__', repr(kind))}"
