"""Exploration as a PettingZoo / Gymnasium environment, for training learned explorers.

The environment runs the mission's world (:mod:`genexplore.mission.world`): the same truth,
team map, lidar, robots and motion rule (a :class:`~genexplore.mission.world.Scene`), the same
predictor (:func:`genexplore.predictors.load_predictor`) and uncertainty signal
(:func:`genexplore.uncertainty.signals.make_signal`), configured by a
:class:`~genexplore.mission.MissionConfig`.  This module keeps only what is the env's own: the
spaces, the crops, the rewards and the Gymnasium wrapper.  What the mission's ACBBA allocation decides (where
each robot goes next) is the agents' action instead::

    from genexplore.interfaces.env import ExploreParallelEnv
    env = ExploreParallelEnv()                 # a seeded generated town per reset, the defaults
    obs, infos = env.reset(seed=0)
    obs, rewards, terms, truncs, infos = env.step({a: env.action_space(a).sample() for a in env.agents})

    import gymnasium, genexplore.interfaces.env           # importing genexplore.interfaces.env registers the id
    single = gymnasium.make("genexplore/Explore-v0")   # one robot, a gymnasium.Env
    single = gymnasium.make("genexplore.interfaces.env:genexplore/Explore-v0")   # imports it on the way

**Time.**  One env step is one prediction period (``mission.prediction_period_s``, 2.5 s): the
robots drive ``mission.steps_per_prediction`` motion steps of ``dt_s`` (5 x 0.5 s), scanning
after each, then the predictor completes the team map and the signal folds it in, as the
mission does every prediction period.

**Action** (per robot): ``Box(-1, 1, (2,), float32)``, a waypoint relative to the robot, in
units of the crop's half-width ``crop_cells / 2 * resolution_m`` (16 m for 64 cells of 0.5 m):
``goal = (x_m + a[0] * half_m, y_m + a[1] * half_m)`` (x east = columns, y north = rows),
clipped to the map.  The robot drives toward it along the shortest path on the team map
(unknown cells count as free, known obstacles inflated by ``robot_radius_m``): the straight
line when it is clear, else the grid planner's path
(:class:`~genexplore.robot.planner.StraightFirstPlanner`), at ``speed_mps``; it stops at the
goal (within ``tasks.reach_radius_m``) and stays put when the goal cannot be reached on the
known map (``info["planned"]`` is False).  Driving, the collision test (a move that would
cross a truly occupied cell is refused, so robots never enter an obstacle) and re-planning
(when a newly seen obstacle cuts the path) are the mission's motion rule
(:class:`genexplore.mission.world.Motion`), so a robot moves as it does in a trial.

**Observation** (per robot): ``Dict(map=Box(0, 1, (4, C, C), float32), position=Box(0, 1, (2,), float32))``
with ``C = crop_cells`` (default 64), an egocentric, north-up crop centred on the robot's
cell (row ``C // 2``, column ``C // 2``; rows run south to north like the grid's):

* channel 0, team map: 0 free, 1 occupied, 0.5 unknown;
* channel 1, predicted map: the predictor's occupancy probability (known cells pinned to the
  observation); with ``predict=False`` the team map's 0 / 1 / 0.5;
* channel 2, uncertainty: the signal's field in bits (0-1); with ``predict=False`` 1 on unknown
  cells, 0 on known ones;
* channel 3, teammates: 1 at the cells of the other robots;

cells outside the map read as occupied, predicted occupied, certain and empty of robots.
``position`` is the robot's ``(x, y)`` as a fraction of the map's width and height.

**Reward** (``reward=``, the same for every robot: the team's progress in the step):

* ``new_cells``: newly observed observable cells / observable cells (an episode sums to the
  explored fraction);
* ``accuracy_gain``: the change of the predicted map's accuracy over the observable cells
  (:func:`genexplore.world.metrics.exploration_metrics`, ``pred_acc_observable``; without prediction
  the observed-only accuracy ``obs_acc_observable``);
* ``entropy_reduction``: the drop of the uncertainty field's sum, in bits per map cell.

**Episode.**  Every robot terminates when the team has explored ``mission.stop_coverage`` of
the observable cells; all are truncated after ``max_steps`` env steps (default
``time_cap_s / prediction_period_s`` = 160).

**Info** (per robot): ``explored`` (the team's explored fraction of the observable cells),
``t_s`` (simulated time), ``planned`` (False when the robot's last waypoint was unreachable on
the known map) and, with prediction or the ``accuracy_gain`` reward, ``accuracy`` (the
predicted map's accuracy over the observable cells; the observed-only accuracy without
prediction).

**Randomness.**  ``reset(seed=s)`` seeds ``self.np_random``; the town seed (for a generated
town), the starts (:func:`genexplore.mission.trial.choose_starts`) and the predictor's
generator are all drawn from it, so the same seed gives the same episode.  The streams are the
trial's (:func:`genexplore.mission.world.mission_streams`): on a given map, ``reset(seed=s)``
starts where ``run_trial(map, config, numpy.random.default_rng(s))`` starts, and the predictor
draws from the same stream.

**Predictor.**  The default is ``prior`` (no learning, ~3 ms on 200 x 200) so that the
environment steps fast; ``predictor="lama"`` or ``"default"`` (the shipped checkpoint) runs the
mission's learned model; ``predict=False`` skips prediction altogether.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from genexplore.core.config import check_bool, check_choice, check_instance, check_int
from genexplore.core.errors import InputError
from genexplore.mission.config import MissionConfig
from genexplore.world.grid import UNKNOWN, OccupancyGrid
from genexplore.world.town import TownConfig

try:  # the env extra: pip install genexplore[env]
    import gymnasium
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("genexplore.interfaces.env needs gymnasium and pettingzoo: "
                      "pip install 'genexplore[env]'") from exc

ENV_ID = "genexplore/Explore-v0"
ENV_REWARDS = ("new_cells", "accuracy_gain", "entropy_reduction")
N_CHANNELS = 4


def _default_mission() -> MissionConfig:
    return MissionConfig(predictor="prior")


@dataclass(frozen=True)
class EnvConfig:
    """What defines the environment besides the map.

    ``mission``: the world's parameters (robots, speed, time step, prediction period, lidar,
    robot radius, starts, uncertainty signal, ``stop_coverage``, ``time_cap_s``); its
    ``predictor`` names the predictor (default ``prior``).  ``crop_cells``: the side of the
    egocentric crop (even, 8-512).  ``reward``: one of :data:`ENV_REWARDS`.  ``predict``: False
    skips prediction (channels 1-2 then show the observed map and its unknown cells).
    ``max_steps``: env steps before truncation (None: ``time_cap_s / prediction_period_s``).
    ``town``: the generated towns' config; ``town_seed``: None draws a town seed from
    ``np_random`` at every reset, an int uses that one town.
    """

    mission: MissionConfig = field(default_factory=_default_mission)
    crop_cells: int = 64
    reward: str = "new_cells"
    predict: bool = True
    max_steps: int | None = None
    town: TownConfig = field(default_factory=TownConfig)
    town_seed: int | None = None

    def __post_init__(self) -> None:
        check_instance("mission", self.mission, MissionConfig)
        check_instance("town", self.town, TownConfig)
        check_int("crop_cells", self.crop_cells, 8, 512)
        if self.crop_cells % 2:
            raise InputError(f"crop_cells must be even, got {self.crop_cells}")
        check_choice("reward", self.reward, ENV_REWARDS)
        check_bool("predict", self.predict)
        if self.max_steps is not None:
            check_int("max_steps", self.max_steps, 1, 10_000_000)
        if self.town_seed is not None:
            check_int("town_seed", self.town_seed, 0)

    @property
    def episode_steps(self) -> int:
        if self.max_steps is not None:
            return self.max_steps
        return max(1, int(math.ceil(self.mission.time_cap_s / self.mission.prediction_period_s - 1e-9)))


_MISSION_FIELDS = {f.name for f in dataclasses.fields(MissionConfig)}
_ENV_FIELDS = {f.name for f in dataclasses.fields(EnvConfig)}


def make_config(config: EnvConfig | None = None, **overrides: Any) -> EnvConfig:
    """``config`` (default :class:`EnvConfig`) with keyword overrides, each an EnvConfig field
    or a MissionConfig field (``n_robots=``, ``predictor=``, ``speed_mps=``...), so that
    ``gymnasium.make(ENV_ID, predictor="lama")`` works."""
    config = EnvConfig() if config is None else config
    check_instance("config", config, EnvConfig)
    env_kw = {k: v for k, v in overrides.items() if k in _ENV_FIELDS}
    mission_kw = {k: v for k, v in overrides.items() if k in _MISSION_FIELDS and k not in _ENV_FIELDS}
    unknown = sorted(set(overrides) - _ENV_FIELDS - _MISSION_FIELDS)
    if unknown:
        raise InputError(f"unknown environment option {unknown[0]!r}; allowed: EnvConfig or MissionConfig fields")
    if mission_kw:
        env_kw["mission"] = dataclasses.replace(env_kw.get("mission", config.mission), **mission_kw)
    return dataclasses.replace(config, **env_kw) if env_kw else config


@functools.cache
def _crop_kernel():
    """The observation's channels 0-2 in one pass (numba: a fancy-indexed lookup and three
    crops cost ~60 us a robot in numpy, a tenth of a 0.5 s env step)."""
    from numba import njit

    @njit(cache=True)
    def kernel(cells, pred, ent, has_pred, row, col, out):  # fmt: skip
        size = out.shape[1]
        half = size // 2
        h, w = cells.shape
        for i in range(size):
            r = row - half + i
            for j in range(size):
                c = col - half + j
                if r < 0 or r >= h or c < 0 or c >= w:
                    out[0, i, j] = 1.0
                    out[1, i, j] = 1.0
                    out[2, i, j] = 0.0
                    out[3, i, j] = 0.0
                    continue
                v = cells[r, c]
                m = np.float32(0.5) if v == 0 else (np.float32(0.0) if v == 1 else np.float32(1.0))
                out[0, i, j] = m
                if has_pred:
                    out[1, i, j] = pred[r, c]
                    e = ent[r, c]
                    out[2, i, j] = 0.0 if e < 0.0 else (1.0 if e > 1.0 else e)
                else:
                    out[1, i, j] = m
                    out[2, i, j] = 1.0 if v == 0 else 0.0
                out[3, i, j] = 0.0

    return kernel


_NO_FIELD = np.zeros((1, 1), dtype=np.float32)
_BELOW_ONE = float(np.nextafter(np.float32(1), np.float32(0)))  # the position box is [0, 1]; keep < 1


def _waypoint(agent: str, action: Any) -> tuple[float, float]:
    """One agent's action as a waypoint in [-1, 1]^2: two finite real numbers (a list, tuple
    or array of shape (2,)), clipped; anything else is one :class:`InputError` naming the agent."""
    try:
        a = np.asarray(action)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (2,) or a.dtype.kind not in "biuf":
        raise InputError(f"action for {agent} must be 2 finite real numbers in [-1, 1], got {action!r}")
    x, y = float(a[0]), float(a[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"action for {agent} must be 2 finite real numbers in [-1, 1], got {action!r}")
    return min(max(x, -1.0), 1.0), min(max(y, -1.0), 1.0)


def _has_free_edge(grid: OccupancyGrid) -> bool:
    """Whether any cell of the map's outer ring is free (else robots cannot start on its edge)."""
    from genexplore.world.grid import FREE

    c = grid.cells
    return bool((c[0] == FREE).any() or (c[-1] == FREE).any() or (c[:, 0] == FREE).any() or (c[:, -1] == FREE).any())


class ExploreParallelEnv(ParallelEnv):
    """The multi-robot exploration environment (PettingZoo parallel API); see the module docstring.

    ``grid``: a user map (an :class:`~genexplore.world.grid.OccupancyGrid`, the truth; used at every
    reset) or None for generated towns.  ``config`` plus keyword overrides (:func:`make_config`).
    ``predictor``: a predictor name (``prior``, ``lama``, ``default``, a checkpoint folder: sets
    ``mission.predictor``) or an already loaded predictor object.
    """

    metadata = {"name": "genexplore_explore_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, grid: OccupancyGrid | None = None, config: EnvConfig | None = None, *,
                 predictor: Any = None, render_mode: str | None = None, **overrides: Any):
        if isinstance(predictor, str):  # a name: as mission.predictor
            overrides["predictor"], predictor = predictor, None
        elif predictor is not None and not callable(getattr(predictor, "predict", None)):
            raise InputError(f"predictor must be a predictor name, a checkpoint folder or an object with "
                             f"predict(), got {type(predictor).__name__} {predictor!r}")
        self.config = make_config(config, **overrides)
        if grid is not None:
            check_instance("grid", grid, OccupancyGrid)
            if self.config.mission.start != "region" and not _has_free_edge(grid):
                # a floor plan walled all round: start in its largest free region, as explore does
                self.config = dataclasses.replace(
                    self.config, mission=dataclasses.replace(self.config.mission, start="region"))
        if render_mode is not None:
            check_choice("render_mode", render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        self._user_grid = grid
        self._worlds: dict[Any, Any] = {}  # town seed (or "user") -> (World, grid, meta), so resets reuse them
        mission = self.config.mission
        self.possible_agents = [f"robot_{i}" for i in range(mission.n_robots)]
        self.agents: list[str] = []
        self._predictor = predictor
        if self.config.predict and predictor is None:
            from genexplore.mission.trial import check_predictor_name
            from genexplore.predictors import load_predictor

            check_predictor_name(mission.predictor)
            self._predictor = load_predictor(mission.predictor)
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        c = self.config.crop_cells

        def obs_space() -> spaces.Dict:
            return spaces.Dict({
                "map": spaces.Box(0.0, 1.0, (N_CHANNELS, c, c), dtype=np.float32),
                "position": spaces.Box(0.0, 1.0, (2,), dtype=np.float32),
            })

        # one space object per agent (each seeded on its own), always the same one
        self._spaces = {a: (obs_space(), spaces.Box(-1.0, 1.0, (2,), dtype=np.float32))
                        for a in self.possible_agents}
        self.sim: _EnvState | None = None

    # -- spaces -----------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent][0]

    def action_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent][1]

    @property
    def np_random(self) -> np.random.Generator:
        if self._np_random is None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random()
        return self._np_random

    # -- the world --------------------------------------------------------------------------
    def _world(self) -> tuple[Any, OccupancyGrid, dict | None]:
        """(the :class:`~genexplore.mission.world.World`, its grid, the town's metadata) for this
        reset; the last 8 are kept, so resets on the same town skip generating it and its
        observable cells."""
        from genexplore.mission.world import World

        if self._user_grid is not None:
            key = "user"
        else:
            key = self.config.town_seed
            if key is None:
                key = int(self.np_random.integers(2**31 - 1))
        hit = self._worlds.get(key)
        if hit is None:
            if self._user_grid is not None:
                grid, meta = self._user_grid, None
            else:
                from genexplore.world.town import town_from_seed

                town = town_from_seed(key, self.config.town)
                grid, meta = town.grid, town.metadata()
            hit = (World(grid), grid, meta)
            if len(self._worlds) >= 8:
                self._worlds.pop(next(iter(self._worlds)))
            self._worlds[key] = hit
        return hit

    def reset(self, seed: int | None = None, options: dict | None = None):
        from genexplore.mission.trial import choose_starts
        from genexplore.mission.world import mission_streams

        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seed)
        rng = self.np_random
        world, grid, meta = self._world()
        streams = mission_streams(rng)  # the trial's layout: the same starts and predictor stream
        starts = choose_starts(grid, self.config.mission, streams.starts)
        self.sim = _EnvState(world, self.config, self._predictor if self.config.predict else None,
                             starts, streams.predictor, meta)
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(self, actions: dict[str, Any]):
        if self.sim is None or not self.agents:
            raise InputError("step() without a running episode: call reset() first")
        if not isinstance(actions, Mapping):
            raise InputError(f"actions must be a dict of agent name -> action, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.possible_agents]
        if unknown:
            raise InputError(f"actions for unknown agent(s) {', '.join(map(repr, unknown))}; "
                             f"agents: {', '.join(self.possible_agents)}")
        sim = self.sim
        goals = {}
        for i, agent in enumerate(self.possible_agents):
            if agent in actions and agent in self.agents:
                goals[i] = _waypoint(agent, actions[agent])
        reward = sim.advance(goals)
        done = sim.explored() >= self.config.mission.stop_coverage - 1e-12
        trunc = sim.n_steps >= self.config.episode_steps
        agents = list(self.agents)
        obs, infos = self._observations(agents), self._infos(agents)
        rewards = {a: float(reward) for a in agents}
        terms = {a: bool(done) for a in agents}
        truncs = {a: bool(trunc and not done) for a in agents}
        if done or trunc:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def _observations(self, agents: list[str] | None = None) -> dict[str, dict[str, np.ndarray]]:
        agents = self.agents if agents is None else agents
        return {a: self.sim.observe(self.possible_agents.index(a)) for a in agents}

    def _infos(self, agents: list[str] | None = None) -> dict[str, dict]:
        agents = self.agents if agents is None else agents
        common = self.sim.info()
        return {a: {**common, "planned": bool(self.sim.planned[self.possible_agents.index(a)])} for a in agents}

    # -- state read by policies, tests and examples ---------------------------------------------
    @property
    def team_map(self) -> np.ndarray:
        """The team's observed map (``uint8`` CellState array; a view, do not write)."""
        return self.sim.map.cells

    @property
    def truth(self) -> np.ndarray:
        return self.sim.world.cells

    @property
    def team_grid(self) -> OccupancyGrid:
        """The team map as an OccupancyGrid in the truth's frame (shares the cells)."""
        return self.sim.map.grid

    @property
    def uncertainty(self) -> np.ndarray | None:
        """The signal's field ``[H, W]`` in bits (None with ``predict=False``)."""
        return None if self.sim.signal is None else self.sim.signal.entropy

    def positions(self) -> np.ndarray:
        """Robot positions ``[n_robots, 2]`` (x_m, y_m)."""
        return self.sim.positions()

    def planner(self):
        """The env's planner (a :class:`~genexplore.robot.planner.GridPlanner` that takes the
        straight line when it is clear), brought up to the team map (for scripted policies that
        price travel as the mission does: the same ``travel_cell_m``)."""
        self.sim.motion.refresh_planner()
        return self.sim.planner

    def action_toward(self, agent: str, goal_xy) -> np.ndarray:
        """The action that sends ``agent`` to ``goal_xy`` (clipped to the action box)."""
        xy = self.sim.robots[self.possible_agents.index(agent)].xy
        a = (np.asarray(goal_xy, dtype=np.float64) - xy) / self.sim.half_m
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the team map (white free, black occupied, grey unknown), the
        predicted occupancy of the unknown cells as a blue tint, robots red; row 0 at the top
        is the map's north edge."""
        if self.render_mode is None or self.sim is None:
            return None
        cells = self.sim.map.cells
        img = np.empty(cells.shape + (3,), dtype=np.uint8)
        img[...] = np.array([[128, 128, 128], [255, 255, 255], [0, 0, 0]], dtype=np.uint8)[cells]
        if self.sim.prediction is not None:
            unknown = cells == UNKNOWN
            img[unknown, 2] = (128 + 127 * self.sim.prediction[unknown]).astype(np.uint8)
        for xy in self.sim.positions():
            r, c = self.sim.map.grid.world_to_cell(xy[0], xy[1])
            img[max(int(r) - 1, 0):int(r) + 2, max(int(c) - 1, 0):int(c) + 2] = (255, 0, 0)
        return img[::-1].copy()

    def close(self) -> None:
        self.sim = None


class _EnvState:
    """One episode's state: the mission's :class:`~genexplore.mission.world.Scene` (world, team
    map, lidar, planner, robots, motion rule) plus the env's prediction, reward and crops.

    Each robot's goal is the one entry of its queue (goal id = robot index, in :attr:`goals`);
    a cut path is re-planned at once (the mission re-plans at the next move; the map is the
    same then), so ``planned`` in the step's info is up to date."""

    def __init__(self, world: Any, config: EnvConfig, predictor: Any, starts_m: np.ndarray,
                 rng_pred: np.random.Generator, town_meta: dict | None):
        from genexplore.mission.plugins import make_planner
        from genexplore.mission.world import Scene
        from genexplore.uncertainty.signals import make_signal

        m = config.mission
        self.cfg, self.m = config, m
        self.scene = Scene(world, m, starts_m, make_planner("straight_first", m, world), own_maps=False)
        self.world, self.map, self.robots = world, self.scene.map, self.scene.robots
        self.planner, self.motion = self.scene.planner, self.scene.motion
        self.res, self.origin, self.shape = world.resolution_m, world.origin_m, world.shape
        self.goals: dict[int, np.ndarray] = {}
        self.predictor, self.rng_pred = predictor, rng_pred
        self.signal = make_signal(None, self.shape, m.entropy) if predictor is not None else None
        self.prediction: np.ndarray | None = None
        self.town_meta = town_meta
        self.n_steps = 0
        self.t_s = 0.0
        self.half_m = config.crop_cells / 2 * self.res
        self.size_m = (self.shape[1] * self.res, self.shape[0] * self.res)
        self._need_acc = config.reward == "accuracy_gain" or predictor is not None
        self.sense()
        self.refresh()
        self.accuracy = self._accuracy()
        self.uncertainty_sum = self._uncertainty_sum()

    # -- parts --------------------------------------------------------------------------------
    @property
    def planned(self) -> list[bool]:
        """Per robot: False when its last waypoint was unreachable on the known map."""
        return [r.planned for r in self.robots]

    def positions(self) -> np.ndarray:
        return self.scene.positions()

    def explored(self) -> float:
        return self.scene.explored()

    def sense(self) -> int:
        """Every robot that moved since its last scan scans the truth (:meth:`Scene.sense`)."""
        return self.scene.sense()

    def _set_goal(self, i: int, goal: np.ndarray) -> None:
        robot = self.robots[i]
        self.goals[i] = goal
        robot.queue = [i]
        robot.clear_path()
        self.motion.ensure_path(robot, self.goals)

    def _check_paths(self) -> None:
        """Re-plan the robots whose remaining path a newly seen obstacle cuts (:meth:`Motion.check_paths`)."""
        for robot in self.scene.check_paths():
            self.motion.ensure_path(robot, self.goals)

    def refresh(self) -> None:
        """Predict and fold the prediction into the signal (skipped without a predictor)."""
        if self.predictor is None:
            return
        preds = self.predictor.predict(self.map.grid, n_samples=self.m.n_samples, generator=self.rng_pred)
        self.prediction = preds[0] if len(preds) == 1 else preds.mean(axis=0)
        truth = self.world.cells if self.m.entropy.signal == "oracle" else None
        self.signal.update(preds, self.map.cells, truth_cells=truth)
        self._pred32 = np.ascontiguousarray(self.prediction, dtype=np.float32)
        self._ent32 = np.ascontiguousarray(self.signal.entropy, dtype=np.float32)

    def _accuracy(self) -> float:
        if not self._need_acc:
            return 0.0
        from genexplore.world.metrics import exploration_metrics

        met = exploration_metrics(self.map.cells, self.world.cells, self.world.observable, self.prediction)
        return float(met["pred_acc_observable"] if self.prediction is not None else met["obs_acc_observable"])

    def _uncertainty_sum(self) -> float:
        if self.signal is None:
            return float(np.count_nonzero(self.map.cells == UNKNOWN))
        return float(np.sum(self.signal.entropy, dtype=np.float64))

    def advance(self, actions: dict[int, tuple[float, float]]) -> float:
        """One env step: set the goals, drive and scan, predict; returns the step's reward."""
        for i, a in actions.items():
            robot = self.robots[i]
            eps = 1e-6 * self.res
            gx = float(robot.xy[0]) + a[0] * self.half_m
            gy = float(robot.xy[1]) + a[1] * self.half_m
            gx = min(max(gx, self.origin[0] + eps), self.origin[0] + self.size_m[0] - eps)
            gy = min(max(gy, self.origin[1] + eps), self.origin[1] + self.size_m[1] - eps)
            self._set_goal(i, np.array([gx, gy]))
        new = 0
        for _ in range(self.m.steps_per_prediction):
            self.scene.move(self.goals)
            new += self.sense()
            self._check_paths()
        self.refresh()
        self.n_steps += 1
        self.t_s += self.m.prediction_period_s
        name = self.cfg.reward
        if name == "new_cells":
            return new / self.world.n_observable
        if name == "accuracy_gain":
            acc = self._accuracy()
            gain, self.accuracy = acc - self.accuracy, acc
            return gain
        total = self._uncertainty_sum()
        drop, self.uncertainty_sum = self.uncertainty_sum - total, total
        return drop / (self.shape[0] * self.shape[1])

    def _cell(self, xy: np.ndarray) -> tuple[int, int]:
        """(row, col) of a point, as :func:`genexplore.world.grid.world_to_cell` (floor), in floats."""
        return (math.floor((float(xy[1]) - self.origin[1]) / self.res),
                math.floor((float(xy[0]) - self.origin[0]) / self.res))

    def observe(self, i: int) -> dict[str, np.ndarray]:
        robot = self.robots[i]
        row, col = self._cell(robot.xy)
        size = self.cfg.crop_cells
        out = np.empty((N_CHANNELS, size, size), dtype=np.float32)
        if self.prediction is None:
            _crop_kernel()(self.map.cells, _NO_FIELD, _NO_FIELD, False, row, col, out)
        else:
            _crop_kernel()(self.map.cells, self._pred32, self._ent32, True, row, col, out)
        half = size // 2
        for j, other in enumerate(self.robots):
            if j != i:
                r, c = self._cell(other.xy)
                r, c = r - row + half, c - col + half
                if 0 <= r < size and 0 <= c < size:
                    out[3, r, c] = 1.0
        top = _BELOW_ONE
        px = min(max((float(robot.xy[0]) - self.origin[0]) / self.size_m[0], 0.0), top)
        py = min(max((float(robot.xy[1]) - self.origin[1]) / self.size_m[1], 0.0), top)
        return {"map": out, "position": np.array([px, py], dtype=np.float32)}

    def info(self) -> dict[str, Any]:
        out = {"explored": float(self.explored()), "t_s": float(self.t_s)}
        if self._need_acc:
            out["accuracy"] = self._accuracy() if self.cfg.reward != "accuracy_gain" else self.accuracy
        return out


class ExploreEnv(gymnasium.Env):
    """One robot's exploration as a :class:`gymnasium.Env` (``gymnasium.make(ENV_ID)``).

    It wraps :class:`ExploreParallelEnv` with ``n_robots=1`` (or the given ``n_robots``, the
    other robots then standing still where they start); spaces, reward and episode as there.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, grid: OccupancyGrid | None = None, config: EnvConfig | None = None, *,
                 predictor: Any = None, render_mode: str | None = None, **overrides: Any):
        overrides.setdefault("n_robots", 1)
        self.par = ExploreParallelEnv(grid, config, predictor=predictor, render_mode=render_mode, **overrides)
        self.render_mode = render_mode
        self.agent = self.par.possible_agents[0]
        self.observation_space = self.par.observation_space(self.agent)
        self.action_space = self.par.action_space(self.agent)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # the parallel env draws from the wrapper's generator, so gymnasium's seeding rules hold
        self.par._np_random = self.np_random
        obs, infos = self.par.reset(options=options)
        return obs[self.agent], infos[self.agent]

    def step(self, action):
        obs, rew, term, trunc, info = self.par.step({self.agent: action})
        a = self.agent
        return obs[a], rew[a], term[a], trunc[a], info[a]

    def render(self):
        return self.par.render()

    def close(self):
        self.par.close()


def _register() -> None:
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="genexplore.interfaces.env:ExploreEnv")


_register()

__all__ = ["ENV_ID", "ENV_REWARDS", "EnvConfig", "ExploreEnv", "ExploreParallelEnv", "make_config"]
