"""The exploration mission: three robots, a lidar, map prediction, generative entropy, ACBBA.

One trial of the paper's "Simulated Exploration Experiments" (Section "Problem Definition and
Approach" for the data flow)::

    every dt_s:     robots move along their planned paths at speed_mps; each lidar scans the
                    truth; seen cells are fused perfectly into the team map and the robot's
                    own map; a path cut by a newly seen obstacle is re-planned.
    every 2.5 s:    the predictor completes the team map (K samples); the generative entropy
                    folds the predictions in; the task pool is updated (frontier tasks added,
                    reached / blocked tasks removed); rewards are recomputed under the
                    selected setting and ACBBA re-allocates over its simulated network
                    (the Team is kept and warm-started across calls); metrics are logged.

Decisions the paper leaves open (tested in ``tests/test_mission.py``):

* **Predictions in every reward setting.**  The predictor runs in the ``constant`` and
  ``visible`` settings too: the predicted-map accuracy is what the experiment compares.
* **Motion.**  A robot follows the first task of its ACBBA path (then the next one, when it
  reaches a task before the next allocation) along a path planned on the known team map
  (unknown treated as free).  The simulator refuses any motion into a truly occupied cell or
  off the map: the robot stops there and re-plans (this never happens in practice, because
  the lidar sees a wall 10 m before the robot can touch it, but it makes "robots never enter
  occupied cells" a guarantee rather than a hope).
* **Reaching a task.**  A task is reached when the robot comes within
  ``tasks.reach_radius_m`` of it; the robot then drives on to the next task of its path.  The
  task pool is told every position the robots passed since the last update, so a task that a
  robot drove through between two allocations is removed as reached.
* **Travel times for ACBBA.**  From a robot to a task: the geodesic on the known map (the
  planner's cost map from the robot's cell, unknown = free), so walls are routed around; from
  a task to a task: the straight line (a geodesic row per task per allocation would cost one
  Dijkstra per task).  Both are symmetric, as ACBBA's travel cache requires.
  ``travel="straight"`` uses straight lines throughout (faster: no Dijkstra per robot per
  allocation; walls are then only seen by the path planner).
* **Starts.**  ``start="together"`` (default) deploys the team at one random free edge cell
  and its nearest free edge neighbours at least ``start_spacing_m`` apart (a team dropped off
  at the map boundary); ``"scattered"`` picks distinct random edge cells.
* **Allocation budget.**  One ACBBA run normally settles in about a hundred messages; a run
  is cut after ``acbba_max_messages`` (logged as ``converged = False``; robots follow the
  bundles they hold, and the messages still in flight are delivered in the next run), so a
  rare oscillating run cannot stall the simulation.
* **Stop.**  At ``time_cap_s``, when the explored fraction reaches ``stop_coverage``, or when
  no task remains and every robot is idle.

Randomness: the trial's generator is split with ``Generator.spawn`` into independent streams
(starts, tasks, network, predictor), so the starts depend only on the trial's seed, not on the
reward setting: every reward of one trial starts from the same cells.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.config import check_choice, check_positive, check_range, from_dict, to_dict
from genexplore.entropy import EntropyConfig, GenerativeEntropy
from genexplore.errors import InputError
from genexplore.grid import OCCUPIED, OccupancyGrid, observable_mask
from genexplore.lidar import Lidar, LidarConfig
from genexplore.planner import polyline_hits, segment_hits, stamp_offsets

REWARDS = ("constant", "visible", "generative")
START_MODES = ("together", "scattered")
TRAVEL_MODES = ("geodesic", "straight")
LOG_FORMAT = "genexplore-trial-v1"


def _default_tasks():
    from genexplore.tasks import TaskConfig

    return TaskConfig()


def _default_acbba():
    from genexplore.acbba import ACBBAConfig

    return ACBBAConfig()


def _default_network():
    from genexplore.acbba import NetworkConfig

    return NetworkConfig()


def _check_int(name: str, value: Any, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    check_range(name, int(value), low, high)


def _check_finite_positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise InputError(f"{name} must be a positive number, got {value!r}")
    check_positive(name, float(value))
    if not math.isfinite(float(value)):
        raise InputError(f"{name} must be finite, got {value!r}")


def check_predictor_name(name: str) -> None:
    """A registered predictor name, ``default``, or an existing checkpoint folder; else ValueError."""
    from genexplore.predictors import available_predictors

    if not isinstance(name, str) or not name:
        raise InputError(f"predictor must be a name or a checkpoint folder, got {name!r}")
    if name in available_predictors() or Path(name).is_dir():
        return
    raise InputError(
        f"unknown predictor {name!r}; allowed: {', '.join(available_predictors())} "
        f"or a checkpoint folder"
    )


@dataclass(frozen=True)
class MissionConfig:
    """Everything that defines one trial except the map and the seed.

    ``speed_mps`` is not given in the paper.  The default 1.0 m/s is calibrated on the paper's
    one observed-only figure: with the visible reward, 3 robots and the 10 m lidar the team
    explores 90 % of the observable cells in 240 / 292 / 245 / 200 / 230 s on towns
    (0, 0)..(0, 4) (mean 241 s; paper: 241 s).  It also sets the speed ACBBA assumes for travel times
    (``acbba.speed_mps`` is overridden with it).
    ``snapshot_coverages`` are the explored fractions at which the team map, the entropy and
    the tasks are kept for the paper's Figures 1-2.  ``frame_period_s`` > 0 records a small
    animation frame (team map + entropy) every that many seconds; 0 records none.
    """

    n_robots: int = 3
    speed_mps: float = 1.0
    dt_s: float = 0.5
    prediction_period_s: float = 2.5
    n_samples: int = 1
    reward: str = "generative"
    predictor: str = "default"
    time_cap_s: float = 400.0
    stop_coverage: float = 0.999
    robot_radius_m: float = 0.5
    start: str = "together"
    start_spacing_m: float = 2.0
    travel: str = "geodesic"
    acbba_max_messages: int = 3000
    snapshot_coverages: tuple[float, ...] = (0.2, 0.35, 0.5)
    frame_period_s: float = 0.0
    lidar: LidarConfig = field(default_factory=LidarConfig)
    tasks: Any = field(default_factory=_default_tasks)
    entropy: EntropyConfig = field(default_factory=EntropyConfig)
    acbba: Any = field(default_factory=_default_acbba)
    network: Any = field(default_factory=_default_network)

    def __post_init__(self) -> None:
        check_choice("reward", self.reward, REWARDS)
        check_predictor_name(self.predictor)
        _check_int("n_robots", self.n_robots, 1, 64)
        _check_int("n_samples", self.n_samples, 1, 256)
        for name in ("speed_mps", "dt_s", "prediction_period_s", "time_cap_s"):
            _check_finite_positive(name, getattr(self, name))
        check_range("robot_radius_m", self.robot_radius_m, 0.0, 10.0)
        check_range("start_spacing_m", self.start_spacing_m, 0.0, 100.0)
        check_range("stop_coverage", self.stop_coverage, 0.0, 1.0)
        if self.stop_coverage == 0.0:
            raise InputError("stop_coverage must be in (0, 1], got 0.0")
        check_choice("start", self.start, START_MODES)
        check_choice("travel", self.travel, TRAVEL_MODES)
        _check_int("acbba_max_messages", self.acbba_max_messages, 1, 10_000_000)
        ratio = self.prediction_period_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise InputError(
                f"prediction_period_s ({self.prediction_period_s}) must be a whole multiple of "
                f"dt_s ({self.dt_s})"
            )
        snaps = tuple(float(v) for v in self.snapshot_coverages)
        if any(not 0.0 < v <= 1.0 for v in snaps) or list(snaps) != sorted(set(snaps)):
            raise InputError(
                f"snapshot_coverages must be increasing fractions in (0, 1], got {self.snapshot_coverages!r}"
            )
        object.__setattr__(self, "snapshot_coverages", snaps)
        check_range("frame_period_s", self.frame_period_s, 0.0, 1e6)
        for name, cls in (("lidar", LidarConfig), ("entropy", EntropyConfig)):
            if not isinstance(getattr(self, name), cls):
                raise InputError(f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        from genexplore.acbba import ACBBAConfig, NetworkConfig
        from genexplore.tasks import TaskConfig

        for name, cls in (("tasks", TaskConfig), ("acbba", ACBBAConfig), ("network", NetworkConfig)):
            value = getattr(self, name)
            if isinstance(value, dict):
                value = from_dict(cls, value)
                object.__setattr__(self, name, value)
            if not isinstance(value, cls):
                raise InputError(f"{name} must be a {cls.__name__}, got {type(value).__name__}")
        if getattr(self.acbba, "speed_mps", self.speed_mps) != self.speed_mps:
            object.__setattr__(self, "acbba", dataclasses.replace(self.acbba, speed_mps=self.speed_mps))

    @property
    def steps_per_prediction(self) -> int:
        return int(round(self.prediction_period_s / self.dt_s))

    @property
    def max_steps(self) -> int:
        return int(math.ceil(self.time_cap_s / self.dt_s - 1e-9))

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "MissionConfig":
        return from_dict(cls, data)


# --------------------------------------------------------------------------------------------
# the trial log
# --------------------------------------------------------------------------------------------
SERIES_COLUMNS = (
    "time_s",
    "explored",
    "pred_acc_observable",
    "pred_acc_all",
    "obs_acc_observable",
    "obs_acc_all",
    "n_tasks",
    "n_messages",
    "converged",
)


@dataclass(eq=False)
class TrialLog:
    """What one trial leaves behind; saved by :meth:`save`, read back by :meth:`load`.

    * ``series``: a ``pandas.DataFrame`` with one row per prediction step (and t = 0):
      :data:`SERIES_COLUMNS` plus ``x_<i>``/``y_<i>`` robot positions (m).
    * ``trajectory_m``: ``float32 [S, R, 2]`` robot positions at every time step;
      ``trajectory_time_s``: ``[S]``.
    * ``truth``, ``team_map``: ``uint8 [H, W]`` ground truth and final team map;
      ``entropy``: ``float32 [H, W]`` final generative entropy.
    * ``snapshots``: explored-fraction key (``"0.20"``) -> arrays ``cells``, ``entropy``,
      ``prediction`` (latest predicted occupancy), ``tasks_m [N, 2]``, ``step`` (index into
      the trajectory), ``time_s``, ``explored``.
    * ``frames``: optional animation frames: ``cells [F, H, W]``, ``entropy`` (uint8, 0-255 for
      0-1 bit) ``[F, H, W]``, ``time_s [F]``, ``positions_m [F, R, 2]``.
    * ``meta``: JSON-ready: map frame, starts, town metadata, end reason, wall-clock timing
      (``timing_s``; the only part that differs between two runs with one seed).
    """

    config: MissionConfig
    series: Any
    trajectory_m: np.ndarray
    trajectory_time_s: np.ndarray
    truth: np.ndarray
    team_map: np.ndarray
    entropy: np.ndarray
    snapshots: dict[str, dict[str, np.ndarray]]
    frames: dict[str, np.ndarray] | None
    meta: dict[str, Any]

    # -- convenience ------------------------------------------------------------------------
    @property
    def resolution_m(self) -> float:
        return float(self.meta["resolution_m"])

    @property
    def origin_m(self) -> tuple[float, float]:
        return tuple(self.meta["origin_m"])  # type: ignore[return-value]

    @property
    def duration_s(self) -> float:
        return float(self.trajectory_time_s[-1])

    def time_to_reach(self, column: str, threshold: float) -> float:
        """First logged time at which ``column`` >= ``threshold``; NaN if never."""
        values = self.series[column].to_numpy()
        hit = np.flatnonzero(values >= threshold - 1e-12)
        return float(self.series["time_s"].iloc[hit[0]]) if hit.size else float("nan")

    # -- persistence ------------------------------------------------------------------------
    def save(self, folder: str | Path) -> Path:
        """Write ``log.json`` (config + meta), ``series.parquet`` and ``arrays.npz`` into ``folder``.

        The folder appears whole or not at all: everything is written into a hidden sibling
        folder that is renamed onto ``folder`` at the end (an existing ``folder`` is replaced).
        """
        folder = Path(folder)
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = folder.parent / f".{folder.name}.tmp-{time.time_ns()}"
        tmp.mkdir()
        try:
            self.series.to_parquet(tmp / "series.parquet", index=False)
            arrays: dict[str, np.ndarray] = {
                "trajectory_m": self.trajectory_m,
                "trajectory_time_s": self.trajectory_time_s,
                "truth": self.truth,
                "team_map": self.team_map,
                "entropy": self.entropy,
            }
            for key, snap in self.snapshots.items():
                for name, arr in snap.items():
                    arrays[f"snap/{key}/{name}"] = np.asarray(arr)
            if self.frames is not None:
                for name, arr in self.frames.items():
                    arrays[f"frames/{name}"] = arr
            np.savez_compressed(tmp / "arrays.npz", **arrays)
            payload = {"format": LOG_FORMAT, "config": self.config.to_dict(), "meta": self.meta}
            (tmp / "log.json").write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
            if folder.exists():
                shutil.rmtree(folder)
            tmp.rename(folder)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "TrialLog":
        import pandas as pd

        folder = Path(folder)
        path = folder / "log.json"
        if not path.is_file():
            raise FileNotFoundError(f"no trial log in {folder} (missing log.json)")
        payload = json.loads(path.read_text())
        if payload.get("format") != LOG_FORMAT:
            raise InputError(f"{path} is not a genexplore trial log (format {payload.get('format')!r})")
        config = MissionConfig.from_dict(payload["config"])
        series = pd.read_parquet(folder / "series.parquet")
        snapshots: dict[str, dict[str, np.ndarray]] = {}
        frames: dict[str, np.ndarray] = {}
        with np.load(folder / "arrays.npz") as data:
            base = {k: data[k] for k in ("trajectory_m", "trajectory_time_s", "truth", "team_map", "entropy")}
            for key in data.files:
                if key.startswith("snap/"):
                    _, level, name = key.split("/", 2)
                    snapshots.setdefault(level, {})[name] = data[key]
                elif key.startswith("frames/"):
                    frames[key.split("/", 1)[1]] = data[key]
        return cls(config=config, series=series, snapshots=dict(sorted(snapshots.items())),
                   frames=frames or None, meta=payload["meta"], **base)

    def equals(self, other: "TrialLog", *, ignore_timing: bool = True) -> bool:
        """Same config, series, arrays and meta (wall-clock timing ignored by default)."""
        if self.config != other.config or not self.series.equals(other.series):
            return False
        for name in ("trajectory_m", "trajectory_time_s", "truth", "team_map", "entropy"):
            if not np.array_equal(getattr(self, name), getattr(other, name)):
                return False
        if self.snapshots.keys() != other.snapshots.keys():
            return False
        for key, snap in self.snapshots.items():
            if snap.keys() != other.snapshots[key].keys() or not all(
                np.array_equal(v, other.snapshots[key][k]) for k, v in snap.items()
            ):
                return False
        if (self.frames is None) != (other.frames is None):
            return False
        if self.frames is not None and not all(
            np.array_equal(v, other.frames.get(k)) for k, v in self.frames.items()
        ):
            return False
        strip = (lambda m: {k: v for k, v in m.items() if k != "timing_s"}) if ignore_timing else (lambda m: m)
        return json.loads(json.dumps(strip(self.meta))) == json.loads(json.dumps(strip(other.meta)))


# --------------------------------------------------------------------------------------------
# starts
# --------------------------------------------------------------------------------------------
def choose_starts(truth: OccupancyGrid, config: MissionConfig, rng: np.random.Generator) -> np.ndarray:
    """Start positions ``[n_robots, 2]`` (x_m, y_m, cell centres) on free edge cells.

    Raises ``ValueError`` when the map has no free edge cell or too few for the team.
    """
    from genexplore.datagen.robots import BounceConfig, start_cells

    cand = start_cells(truth, BounceConfig(n_robots=config.n_robots, robot_radius_m=config.robot_radius_m))
    n = config.n_robots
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
                f"map has no {n} free edge cells at least start_spacing_m={config.start_spacing_m} m "
                f"apart for the team"
            )
        chosen = np.stack(picked)
    x, y = truth.cell_to_world(chosen[:, 0], chosen[:, 1])
    return np.stack([x, y], axis=1)


# --------------------------------------------------------------------------------------------
# the simulation
# --------------------------------------------------------------------------------------------
class _Robot:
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


class _Mission:
    """The state of one running trial (see the module docstring for the loop)."""

    def __init__(self, truth: OccupancyGrid, config: MissionConfig, predictor: Any, starts_m: np.ndarray,
                 town_meta: dict | None, streams: list[np.random.Generator]):
        from genexplore.acbba import Team
        from genexplore.planner import GridPlanner
        from genexplore.rewards import make_reward
        from genexplore.tasks import TaskPool

        self.cfg = config
        self.predictor = predictor
        self.rng_tasks, self.rng_net, self.rng_pred = streams
        self.res = truth.resolution_m
        self.origin = truth.origin_m
        self.shape = truth.shape
        self.truth_cells = np.ascontiguousarray(truth.cells)
        self.occupied_truth = self.truth_cells == OCCUPIED
        self.observable = observable_mask(truth)
        self.n_observable = max(int(self.observable.sum()), 1)
        self.team_map = np.zeros(self.shape, dtype=np.uint8)
        self.team_grid = OccupancyGrid(self.team_map, self.res, self.origin)
        self.lidar = Lidar(config.lidar, self.res, self.origin)
        self.reach_m = float(config.tasks.reach_radius_m)
        self.planner = GridPlanner(self.res, robot_radius_m=config.robot_radius_m, origin_m=self.origin,
                                   goal_tolerance_m=self.reach_m)
        self.entropy = GenerativeEntropy(self.shape, config.entropy)
        self.pool = TaskPool(self.team_grid, config.tasks, self.rng_tasks)
        reward_kw = {"range_m": config.lidar.range_m, "n_rays": config.lidar.n_rays} if config.reward == "visible" else {}
        self.reward_fn = make_reward(config.reward, **reward_kw)
        self.robots = [_Robot(i, xy, self.shape) for i, xy in enumerate(starts_m)]
        self.starts_m = np.asarray(starts_m, dtype=np.float64)
        self.n_known_observable = 0
        self.occupied_known = np.zeros(self.shape, dtype=bool)
        self.scan_reach_cells = int(math.ceil(config.lidar.range_m / self.res)) + 2
        self.new_occupied: list[np.ndarray] = []  # (row, col) of obstacles seen since the last check
        self.map_dirty = True  # the planner's copy of the team map is out of date
        self.prediction: np.ndarray | None = None  # latest mean occupancy probability [H, W]
        self.visited: list[np.ndarray] = []  # robot positions since the last task update
        self.tasks_by_id: dict[int, np.ndarray] = {}  # task id -> position (m), set by allocate
        self.team = Team(self._position_map(), config.acbba, config.network, self.rng_net,
                         travel_time=self._travel_time)
        self.town_meta = town_meta
        self.n_messages = 0
        self.converged = True
        self.timing = {"predict": 0.0, "entropy": 0.0, "tasks": 0.0, "reward": 0.0,
                       "allocate": 0.0, "motion": 0.0, "scan": 0.0, "metrics": 0.0}

    # -- helpers ----------------------------------------------------------------------------
    def positions(self) -> np.ndarray:
        return np.stack([r.xy for r in self.robots])

    def _position_map(self) -> dict[int, tuple[float, float]]:
        return {r.index: (float(r.xy[0]), float(r.xy[1])) for r in self.robots}

    def _travel_time(self, agent_id: int, from_xy: np.ndarray, to_xy: np.ndarray) -> np.ndarray:
        """Robot -> tasks: geodesic on the known map; task -> tasks: straight line."""
        from_xy = np.asarray(from_xy, dtype=np.float64)
        to_xy = np.asarray(to_xy, dtype=np.float64).reshape(-1, 2)
        if self.cfg.travel == "geodesic" and np.array_equal(from_xy, self.robots[agent_id].xy):
            self._refresh_planner()
            return self.planner.travel_time_s(from_xy, to_xy, self.cfg.speed_mps)
        return np.hypot(*(to_xy - from_xy).T) / self.cfg.speed_mps

    def _refresh_planner(self) -> None:
        if self.map_dirty:
            self.planner.update(self.team_map)
            self.map_dirty = False

    def explored(self) -> float:
        return self.n_known_observable / self.n_observable

    # -- sensing ----------------------------------------------------------------------------
    def scan(self, robot: _Robot) -> None:
        t0 = time.process_time()
        new = self.lidar.scan(self.truth_cells, robot.xy[0], robot.xy[1], self.team_map, robot.own_map,
                              count_within=self.observable)
        if new:
            self.n_known_observable += new
            # planning treats unknown as free, so only newly seen obstacles change plans; the
            # lidar only writes cells within its range, so only that window is compared
            k = self.scan_reach_cells
            r0 = max(int((robot.xy[1] - self.origin[1]) / self.res) - k, 0)
            c0 = max(int((robot.xy[0] - self.origin[0]) / self.res) - k, 0)
            win = (slice(r0, r0 + 2 * k + 1), slice(c0, c0 + 2 * k + 1))
            fresh = (self.team_map[win] == OCCUPIED) & ~self.occupied_known[win]
            if fresh.any():
                self.occupied_known[win] |= fresh
                rows, cols = np.nonzero(fresh)
                self.new_occupied.append(np.column_stack([rows + r0, cols + c0]))
                self.map_dirty = True
        self.timing["scan"] += time.process_time() - t0

    # -- prediction, tasks, allocation ------------------------------------------------------
    def predict(self) -> None:
        t0 = time.process_time()
        preds = self.predictor.predict(self.team_grid, n_samples=self.cfg.n_samples, generator=self.rng_pred)
        t1 = time.process_time()
        self.prediction = preds[0] if len(preds) == 1 else preds.mean(axis=0)
        self.entropy.update(preds, self.team_map)
        self.timing["predict"] += t1 - t0
        self.timing["entropy"] += time.process_time() - t1

    def allocate(self) -> None:
        from genexplore.acbba import Task

        t0 = time.process_time()
        passed = np.concatenate([self.positions(), *self.visited]) if self.visited else self.positions()
        self.visited = []
        self.pool.update(self.team_map, passed)
        t1 = time.process_time()
        ids = np.asarray(self.pool.ids, dtype=np.int64)
        pos = np.asarray(self.pool.positions_m(), dtype=np.float64).reshape(-1, 2)
        rewards = np.asarray(self.reward_fn(self.team_grid, self.entropy.entropy, pos), dtype=np.float64)
        t2 = time.process_time()
        self._refresh_planner()
        self.team.set_positions(self._position_map())
        self.team.set_tasks([Task(int(i), float(p[0]), float(p[1]), float(c)) for i, p, c in zip(ids, pos, rewards)])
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
        self.timing["tasks"] += t1 - t0
        self.timing["reward"] += t2 - t1
        self.timing["allocate"] += time.process_time() - t2

    # -- motion -----------------------------------------------------------------------------
    def _ensure_path(self, robot: _Robot, tasks: dict[int, np.ndarray]) -> None:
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
        return not segment_hits(self.occupied_truth, a[0], a[1], b[0], b[1], self.origin[0], self.origin[1],
                                self.res, -1, -1, True)

    def move(self, robot: _Robot, tasks: dict[int, np.ndarray]) -> None:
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

    def check_paths(self) -> None:
        """Re-plan every robot whose remaining path passes too close to a newly seen obstacle.

        The planner's rule (:mod:`genexplore.planner`): a cell is blocked when its centre lies
        closer than ``robot_radius_m / res + 0.5`` cells (at least its 8 neighbours) to an
        occupied cell's centre.  Only the obstacles seen since the last check can newly block a
        path, so their footprints (:func:`genexplore.planner.inflation_offsets`) are stamped
        into a mask that is tested at points sampled every quarter cell along the rest of each
        path; this avoids rebuilding the planner's obstacle map every step.
        """
        if not self.new_occupied:
            return
        cells = np.concatenate(self.new_occupied).astype(np.int64)
        self.new_occupied = []
        newly_blocked = np.zeros(self.shape, dtype=bool)
        stamp_offsets(newly_blocked, cells[:, 0], cells[:, 1], *self.planner.offsets)
        for robot in self.robots:
            if robot.path is None:
                continue
            way = np.vstack([robot.xy, robot.path[robot.leg:]])
            if polyline_hits(newly_blocked, way, self.origin[0], self.origin[1], self.res, True, False):
                robot.clear_path()

    # -- logging ----------------------------------------------------------------------------
    def metrics(self) -> dict[str, float]:
        from genexplore.metrics import exploration_metrics

        t0 = time.process_time()
        m = exploration_metrics(self.team_map, self.truth_cells, self.observable, self.prediction)
        self.timing["metrics"] += time.process_time() - t0
        return {
            "explored": m["explored_fraction"],
            "pred_acc_observable": m["pred_accuracy_observable"],
            "pred_acc_all": m["pred_accuracy_all"],
            "obs_acc_observable": m["observed_accuracy_observable"],
            "obs_acc_all": m["observed_accuracy_all"],
        }

    def run(self, progress: bool) -> TrialLog:
        import pandas as pd

        cfg = self.cfg
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        rows: list[dict[str, Any]] = []
        traj = [self.positions().copy()]
        traj_t = [0.0]
        snapshots: dict[str, dict[str, np.ndarray]] = {}
        pending_snaps = list(cfg.snapshot_coverages)
        frames: dict[str, list] = {"cells": [], "entropy": [], "time_s": [], "positions_m": []}
        next_frame_t = 0.0
        reason = "time_cap"

        def log(t_s: float, step: int) -> None:
            nonlocal next_frame_t
            m = self.metrics()
            row: dict[str, Any] = {"time_s": t_s, **m, "n_tasks": int(len(self.pool.ids)),
                                   "n_messages": int(self.n_messages), "converged": bool(self.converged)}
            for r in self.robots:
                row[f"x_{r.index}"] = float(r.xy[0])
                row[f"y_{r.index}"] = float(r.xy[1])
            rows.append(row)
            while pending_snaps and m["explored"] >= pending_snaps[0] - 1e-12:
                level = pending_snaps.pop(0)
                snapshots[f"{level:.2f}"] = {
                    "cells": self.team_map.copy(),
                    "entropy": self.entropy.entropy.astype(np.float32),
                    "prediction": np.asarray(self.prediction, dtype=np.float32),
                    "tasks_m": np.asarray(self.pool.positions_m(), dtype=np.float64).reshape(-1, 2),
                    "step": np.int64(step),
                    "time_s": np.float64(t_s),
                    "explored": np.float64(m["explored"]),
                }
            if cfg.frame_period_s > 0 and t_s >= next_frame_t - 1e-9:
                frames["cells"].append(self.team_map.copy())
                frames["entropy"].append(np.round(self.entropy.entropy * 255).astype(np.uint8))
                frames["time_s"].append(t_s)
                frames["positions_m"].append(self.positions().astype(np.float32))
                next_frame_t += cfg.frame_period_s

        for robot in self.robots:
            self.scan(robot)
        self.predict()
        self.allocate()
        log(0.0, 0)

        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.max_steps, desc=f"trial ({cfg.reward})", unit="step", leave=False)
        try:
            for step in range(1, cfg.max_steps + 1):
                t_s = step * cfg.dt_s
                t0 = time.process_time()
                for robot in self.robots:
                    self.move(robot, self.tasks_by_id)
                self.timing["motion"] += time.process_time() - t0
                for robot in self.robots:
                    self.scan(robot)
                t0 = time.process_time()
                self.check_paths()
                self.timing["motion"] += time.process_time() - t0
                traj.append(self.positions().copy())
                self.visited.append(traj[-1])
                traj_t.append(t_s)
                if bar is not None:
                    bar.update(1)
                done = self.explored() >= cfg.stop_coverage - 1e-12
                if step % cfg.steps_per_prediction == 0 or done or step == cfg.max_steps:
                    self.predict()
                    self.allocate()
                    log(t_s, step)
                    if done:
                        reason = "coverage"
                        break
                    if len(self.pool.ids) == 0 and all(not r.queue for r in self.robots):
                        reason = "no_tasks"
                        break
        finally:
            if bar is not None:
                bar.close()

        series = pd.DataFrame(rows)
        frame_arrays = None
        if frames["cells"]:
            frame_arrays = {
                "cells": np.stack(frames["cells"]),
                "entropy": np.stack(frames["entropy"]),
                "time_s": np.asarray(frames["time_s"], dtype=np.float64),
                "positions_m": np.stack(frames["positions_m"]),
            }
        meta = {
            "resolution_m": self.res,
            "origin_m": list(self.origin),
            "shape": list(self.shape),
            "starts_m": self.starts_m.tolist(),
            "n_observable": int(self.observable.sum()),
            "end_reason": reason,
            "predictor": getattr(self.predictor, "name", type(self.predictor).__name__),
            "town": self.town_meta,
            "timing_s": {"wall": time.perf_counter() - wall0, "cpu": time.process_time() - cpu0, **self.timing},
        }
        return TrialLog(
            config=cfg,
            series=series,
            trajectory_m=np.asarray(traj, dtype=np.float32),
            trajectory_time_s=np.asarray(traj_t, dtype=np.float64),
            truth=self.truth_cells.copy(),
            team_map=self.team_map.copy(),
            entropy=self.entropy.entropy.astype(np.float32),
            snapshots=snapshots,
            frames=frame_arrays,
            meta=meta,
        )


def run_trial(
    truth: Any,
    config: MissionConfig,
    rng: np.random.Generator,
    *,
    predictor: Any = None,
    progress: bool = False,
) -> TrialLog:
    """Run one exploration trial on ``truth`` (a :class:`~genexplore.town.Town` or an
    :class:`~genexplore.grid.OccupancyGrid`) and return its :class:`TrialLog`.

    ``predictor`` overrides ``config.predictor`` (an already loaded predictor, so that a batch of
    trials loads the model once).  Bad input (a map with no free edge cell to start from, more
    robots than start cells) raises ``ValueError`` before any work.
    """
    if not isinstance(config, MissionConfig):
        raise InputError(f"config must be a MissionConfig, got {type(config).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    town_meta = None
    if isinstance(truth, OccupancyGrid):
        grid = truth
    elif isinstance(getattr(truth, "grid", None), OccupancyGrid):
        grid = truth.grid
        town_meta = truth.metadata() if hasattr(truth, "metadata") else None
    else:
        raise InputError(f"truth must be a Town or an OccupancyGrid, got {type(truth).__name__}")
    rng_starts, *streams = rng.spawn(4)
    starts = choose_starts(grid, config, rng_starts)
    if predictor is None:
        from genexplore.predictors import load_predictor

        predictor = load_predictor(config.predictor)
    mission = _Mission(grid, config, predictor, starts, town_meta, streams)
    return mission.run(progress)
