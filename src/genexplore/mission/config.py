"""The mission's configuration: everything that defines one trial except the map and the seed.

The config is a value: it is valid or not by itself, whatever the file system holds and
whichever predictor plug-ins are installed.  A predictor is named here by a string (a
registered name, ``default`` or a checkpoint folder); whether that name can be loaded is
checked where it is loaded (:func:`genexplore.mission.run_trial`, the experiment's start), so a
finished experiment stays readable after its checkpoint folder was moved.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from genexplore.allocation.acbba import ACBBAConfig, NetworkConfig
from genexplore.allocation.rewards import available_rewards
from genexplore.allocation.tasks import TaskConfig
from genexplore.core.config import (
    check_bool,
    check_choice,
    check_instance,
    check_int,
    check_number,
    check_positive,
    check_range,
    from_dict,
    to_dict,
)
from genexplore.core.errors import InputError
from genexplore.robot.lidar import LidarConfig
from genexplore.uncertainty.signals import SIGNALS, SignalConfig

START_MODES = ("together", "scattered", "region")
TRAVEL_MODES = ("geodesic", "straight")

#: The signal and task set of the default ``generative`` setting: the best measured on tuning
#: towns (seed 1, trials 0-5; the experiment reports seed 0), see REPRODUCTION.md: the binary
#: entropy of the latest predicted probability (``predictive``; a running mean, ``stream``,
#: scored the same AUROC and was slower to 99.8 % there), tasks at every long frontier and at
#: every cluster of at least 4 unknown cells above 0.5 bits (``covering``; single-cell clusters
#: scattered the team more), and a visible-entropy floor of weight 1e-3 so the robots never idle.
DEFAULT_SIGNAL = "predictive"
DEFAULT_TASK_PRESET = "covering"
DEFAULT_MIN_UNCERTAINTY_CELLS = 4
DEFAULT_FALLBACK_WEIGHT = 1e-3

#: The stall detector (:class:`genexplore.mission.loop.Simulation`): the team is *stalled* when
#: for this long it has neither newly seen 1 m^2 of the map in a prediction period nor reached a
#: task, while the team map still has a frontier.  Every trial logs it (the ``stalled`` column);
#: with ``stall_floor_weight`` > 0 the ``generative`` reward reacts by raising its
#: visible-entropy floor to that weight until the team makes progress again.  A constant floor
#: of 0.3 ends the stalls on floor plans but costs the towns (where stalls are rare) 10 % of
#: their time to 99.8 %: reacting only when stalled keeps the towns' low floor.
DEFAULT_STALL_WINDOW_S = 20.0
DEFAULT_STALL_FLOOR_WEIGHT = 0.3

#: The task life cycle (:class:`genexplore.mission.loop.TaskLifecycle`,
#: :meth:`genexplore.allocation.tasks.TaskPool.retire`): a task that has been a robot's goal
#: for more than ``max(retire_travel_factor * its travel time at assignment, retire_min_s)``
#: while its reward did not fall is retired, and no task is proposed in the square of
#: half-width ``retire_radius_m`` around a retired (or reached) task until 1 m^2 more of it is
#: known.  3x the travel time leaves room for detours around obstacles found on the way; the
#: 30 s floor for the replans of a near goal; 5 m is the reward box's half-width.
DEFAULT_RETIRE_TRAVEL_FACTOR = 3.0
DEFAULT_RETIRE_MIN_S = 30.0
DEFAULT_RETIRE_RADIUS_M = 5.0
#: Whether reached tasks' areas are remembered as well (``retire_reached``).  Off: on tuning
#: floor plans (generated, seeds 11-12, 2 starts each) remembering them left frontiers the team
#: still had to visit without a task (a robot passing a task does not see everything near it),
#: and a stall of 87.5 s followed; the goals the life cycle retires are the ones that livelock.
DEFAULT_RETIRE_REACHED = False

#: Goal hysteresis of ACBBA (:meth:`genexplore.allocation.acbba.Team.set_goals`): a robot
#: keeps its current goal unless a new bundle beats it by this relative margin of the goal's
#: discounted reward.  Measured with the life cycle on, ``lama``, on tuning maps the
#: reproduction does not use: towns (5, 0)-(5, 5) (time to 99.8 % predicted-map accuracy) and
#: generated floor plans of seeds 11 and 12, two starts each, 300 s (explored at the cap).
#: Margin 0: towns median 148.8 s, plans 99.9 / 99.9 / 99.4 / 96.6 % explored; 0.05: towns
#: paired median -2.5 s (-22.5 to +10 s), plans within 1 point (99.9 / 99.9 / 99.4 / 95.7 %);
#: 0.1 and 0.25: towns within noise (0.25: paired median -6 s) but one plan run fell from 96.6
#: to 83-84 % (robots held far goals while nearer rooms stayed unseen).  Hysteresis buys nothing
#: measurable there.  0.05 was then the default, until the floor-plan experiment
#: (docs/floorplans.md) showed it livelocking on a real plan (kth_50052753, trial 6: the team
#: stuck at 76.5 % explored from 100 s to the 300 s cap, reaching and re-reaching the same
#: tasks, which the stall detector counts as progress; with margin 0 the same trial reached
#: 91.1 %, the plan's ceiling).  With no gain measured anywhere, it is off by default (0).
DEFAULT_GOAL_MARGIN = 0.0

#: Every signal scored at the snapshots (``uncertainty.csv``), the oracle included.
SCORED_SIGNALS = ("paper", "predictive", "stream", "samples", "oracle")

#: The learned error head (:mod:`genexplore.predictors.error_head`) as the signal
#: ``error-head``: its network is a predictor's (torch, a checkpoint), so ``uncertainty/``, a
#: layer below ``predictors/``, cannot hold it; the mission, which wires predictors and signals
#: together, registers it here as a lazy target (nothing is imported until a trial uses it).
#: It is no default and not in :data:`SCORED_SIGNALS`, so every existing setting's trial logs
#: stay as they were; ``generative-error-head`` (below) or ``entropy="error-head"`` selects it.
ERROR_HEAD_SIGNAL = "error-head"
SIGNALS.register(ERROR_HEAD_SIGNAL, "genexplore.predictors.error_head:ErrorHeadSignal")

#: The experiment's reward settings: a name and the mission fields it pins on top of the base
#: config.  The paper's baselines (``constant``, ``visible``) and its literal generative entropy
#: (``generative-paper``: the saturating belief over the paper's task set) keep main's task set
#: and reward exactly, so their trial logs are those of the literal reproduction; ``generative``
#: is this project's method (the defaults of :class:`MissionConfig`).  Any other registered reward
#: is a setting of its own name that pins only the reward.
_PAPER_MISSION = {"resolvable_only": False, "stall_floor_weight": 0.0, "retire_tasks": False, "goal_margin": 0.0}
SETTINGS: dict[str, dict[str, Any]] = {
    "constant": {"reward": "constant", "signal": "paper", "tasks": "paper", **_PAPER_MISSION},
    "visible": {"reward": "visible", "signal": "paper", "tasks": "paper", **_PAPER_MISSION},
    "generative": {"reward": "generative"},
    "generative-paper": {"reward": "generative", "signal": "paper", "tasks": "paper",
                         "reward_fallback_weight": 0.0, **_PAPER_MISSION},
    # this project's method with the learned error head as its signal (a candidate, not a default)
    "generative-error-head": {"reward": "generative", "signal": ERROR_HEAD_SIGNAL},
    # the field's baselines (genexplore.allocation.frontier): they ignore the rewards and the
    # uncertainty, and drive to frontier tasks of the default (covering) task set
    "nearest-frontier": {"reward": "constant", "allocator": "nearest-frontier", **_PAPER_MISSION},
    "coordinated-frontier": {"reward": "constant", "allocator": "coordinated-frontier", **_PAPER_MISSION},
    # issue-23 samplers: the map stays the predictor's, the K samples of maskgit feed the signal
    # from the start (samples) or once half the map is known (hybrid: the fast signal early)
    "generative-samples": {"reward": "generative", "sampler": "maskgit"},
    "generative-hybrid": {"reward": "generative", "sampler": "maskgit", "sampler_from_explored": 0.5},
    # the schedules measured beside it on the tuning towns (REPRODUCTION.md): earlier explored
    # shares, and the confidence switch at three mean entropies of lama's prediction over the
    # unknown cells (0.20 / 0.15 / 0.10 bits; a generative trial there shows 0.08-0.22 bits at
    # 35 % explored and 0.05-0.13 at 50 %, and reaches 99.8 % accuracy at 50-65 % explored);
    # none beat generative, there or on the 20 towns (0.35 and 0.10 bits: paired +1.2 and 0.0 s
    # at 99.8 %, p = 0.40 and 0.84): kept as candidates so the documented commands rerun
    "generative-hybrid-0.2": {"reward": "generative", "sampler": "maskgit", "sampler_from_explored": 0.2},
    "generative-hybrid-0.35": {"reward": "generative", "sampler": "maskgit", "sampler_from_explored": 0.35},
    "generative-confident-0.20": {"reward": "generative", "sampler": "maskgit", "sampler_below_entropy_bits": 0.20},
    "generative-confident-0.15": {"reward": "generative", "sampler": "maskgit", "sampler_below_entropy_bits": 0.15},
    "generative-confident-0.10": {"reward": "generative", "sampler": "maskgit", "sampler_below_entropy_bits": 0.10},
    # the joint box reward on maskgit's samples (one uncertain building counts once per box)
    "generative-joint-samples": {"reward": "generative-joint", "sampler": "maskgit"},
}


def available_settings() -> tuple[str, ...]:
    """The experiment's reward settings: :data:`SETTINGS`, then every other registered reward
    (:func:`genexplore.allocation.rewards.available_rewards`, read now, so rewards registered
    later count)."""
    return tuple(SETTINGS) + tuple(r for r in available_rewards() if r not in SETTINGS)


def apply_setting(config: "MissionConfig", name: str) -> "MissionConfig":
    """``config`` with the fields the setting ``name`` pins (see :data:`SETTINGS`)."""
    check_choice("reward setting", name, available_settings())
    pins = SETTINGS.get(name, {"reward": name})
    changes: dict[str, Any] = {"reward": pins["reward"]}
    if "signal" in pins:
        changes["entropy"] = dataclasses.replace(config.entropy, signal=pins["signal"])
    if "tasks" in pins:
        changes["tasks"] = _task_preset(pins["tasks"], config.tasks)
    changes.update({k: v for k, v in pins.items() if k not in ("reward", "signal", "tasks")})
    return dataclasses.replace(config, **changes)


def _task_preset(name: str, base: TaskConfig | None = None) -> TaskConfig:
    """The task preset ``name``, keeping ``base``'s fields that no preset sets (counts, radii)."""
    from genexplore.allocation.tasks import TASK_PRESETS

    check_choice("task preset", name, TASK_PRESETS)
    covering = set().union(*(set(v) for v in TASK_PRESETS.values()))
    keep = {} if base is None else {k: v for k, v in to_dict(base).items() if k not in covering}
    return TaskConfig.preset(name, **keep)


def _default_tasks() -> TaskConfig:
    return dataclasses.replace(_task_preset(DEFAULT_TASK_PRESET),
                               min_uncertainty_cells=DEFAULT_MIN_UNCERTAINTY_CELLS)


def _default_entropy() -> SignalConfig:
    return SignalConfig(signal=DEFAULT_SIGNAL)


#: The most simulation steps a trial may take (400 s at 0.5 s is 800; a million steps of a
#: trial log would hold gigabytes of trajectory): bounds ``time_cap_s / dt_s``.
MAX_STEPS = 1_000_000

#: Upper bound on the robots' speed: far above any ground robot, low enough that one time step
#: cannot jump across the map (and past every wall check) on a city-sized map.
MAX_SPEED_MPS = 100.0


def check_predictor_spec(name: Any) -> str:
    """A predictor is named by a non-empty string; what it names is checked when it is loaded."""
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"predictor must be a name or a checkpoint folder, got {name!r}")
    return name


@dataclass(frozen=True)
class MissionConfig:
    """Everything that defines one trial except the map and the seed.

    ``speed_mps`` is not given in the paper.  The default 1.0 m/s is calibrated on the paper's
    one observed-only figure: with the visible reward, 3 robots and the 10 m lidar the team
    explores 90 % of the observable cells in 240 / 292 / 245 / 200 / 230 s on towns
    (0, 0)..(0, 4) (mean 241 s; paper: 241 s).  It also sets the speed ACBBA assumes for travel
    times (``acbba.speed_mps`` is overridden with it).
    ``snapshot_coverages`` are the explored fractions at which the team map, the entropy and
    the tasks are kept for the paper's Figures 1-2, with every signal of ``scored_signals``
    evaluated on the same predictions (``signal/<name>``) so that the uncertainty can be scored
    afterwards (:mod:`genexplore.experiment.uncertainty`).  Scoring is asked for, not done by
    default (``scored_signals=()``): it changes nothing in the trial, yet its ``samples``
    signal runs eight flipped predictions at every snapshot, about a tenth of a default
    trial's CPU time.  ``genexplore experiment`` asks for :data:`SCORED_SIGNALS` unless told
    ``--no-score-signals``; ``genexplore explore`` only with ``--score-signals``.

    The uncertainty signal that drives the ``generative`` reward is ``entropy.signal``
    (``entropy`` may be given as a signal name); the default is the best measured
    (:data:`DEFAULT_SIGNAL`, :data:`DEFAULT_TASK_PRESET` tasks, a visible-entropy floor of
    weight ``reward_fallback_weight``).  ``augment`` runs a deterministic predictor on the 8
    flips and rotations of the map (one batch) and passes the 8 predictions on, for the
    ``samples`` signal.  :func:`apply_setting` gives the experiment's settings, among them the
    paper's literal ``generative-paper``.  ``frame_period_s`` > 0 records a small
    animation frame (team map + entropy) every that many seconds; 0 records none.

    ``allocator`` names the task allocator (:data:`genexplore.mission.plugins.ALLOCATORS`:
    ``acbba``, the paper's; ``nearest-frontier`` and ``coordinated-frontier``, the field's
    baselines).  ``resolvable_only``: the reward and the uncertainty tasks count a cell's
    uncertainty only while some scan could still resolve it
    (:meth:`genexplore.mission.loop.Simulation.resolvable_uncertainty`).  ``stall_window_s`` and
    ``stall_floor_weight``: the stall detector and its reaction
    (:data:`DEFAULT_STALL_WINDOW_S`).  ``retire_tasks``, ``retire_travel_factor``,
    ``retire_min_s``, ``retire_radius_m`` and ``retire_reached``: the task life cycle
    (:data:`DEFAULT_RETIRE_TRAVEL_FACTOR`); ``goal_margin``: ACBBA's goal hysteresis, a
    relative margin (:data:`DEFAULT_GOAL_MARGIN`; 0 turns it off).  The paper's settings turn
    all of these off; the frontier baselines too (they keep their own rules).

    ``sampler``: a second, sampling predictor (e.g. ``maskgit``) whose ``sampler_samples``
    samples feed the uncertainty signal, while the predicted map (the accuracy the trial
    reports) stays ``predictor``'s; ``''`` (default): the predictor's own predictions feed both.
    ``sampler_from_explored``: the sampler runs only once the team has explored this share of
    the observable cells (the hybrid schedule: the fast predictor's signal early, the samples'
    later); 0 runs it from the start.  ``sampler_below_entropy_bits``: the confidence switch
    beside it: the sampler runs only once the mean binary entropy (bits) of the predictor's own
    latest prediction over the still-unknown cells has fallen below this value (the predictor is
    then confident, and its confidently wrong cells, unseen buildings it paints free, are what
    the samples can add); 0 (default) turns it off.  When both switches are set, both must hold
    at the same prediction step.  The switch is one-way (latched): from the first step at which
    it fires the sampler feeds the signal to the end of the trial, even if a later prediction is
    less confident (the explored share never falls, so the explored switch is one-way by itself;
    a latched entropy switch keeps the two alike, and the signal does not flip between the two
    predictors' fields from one step to the next).  The entropy is computed only until the
    switch fires, from the prediction the step makes anyway.  The sampler draws from the
    predictor stream, which a deterministic predictor does not consume, so trials without a
    sampler are unchanged.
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
    reward_fallback_weight: float = DEFAULT_FALLBACK_WEIGHT
    augment: bool = False
    allocator: str = "acbba"
    resolvable_only: bool = True
    stall_window_s: float = DEFAULT_STALL_WINDOW_S
    stall_floor_weight: float = DEFAULT_STALL_FLOOR_WEIGHT
    retire_tasks: bool = True
    retire_travel_factor: float = DEFAULT_RETIRE_TRAVEL_FACTOR
    retire_min_s: float = DEFAULT_RETIRE_MIN_S
    retire_radius_m: float = DEFAULT_RETIRE_RADIUS_M
    retire_reached: bool = DEFAULT_RETIRE_REACHED
    goal_margin: float = DEFAULT_GOAL_MARGIN
    sampler: str = ""
    sampler_samples: int = 4
    sampler_from_explored: float = 0.0
    sampler_below_entropy_bits: float = 0.0
    scored_signals: tuple[str, ...] = ()
    lidar: LidarConfig = field(default_factory=LidarConfig)
    tasks: TaskConfig = field(default_factory=_default_tasks)
    entropy: SignalConfig = field(default_factory=_default_entropy)
    acbba: ACBBAConfig = field(default_factory=ACBBAConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)

    def __post_init__(self) -> None:
        check_choice("reward", self.reward, available_rewards())
        check_predictor_spec(self.predictor)
        check_int("n_robots", self.n_robots, 1, 64)
        check_int("n_samples", self.n_samples, 1, 256)
        check_number("speed_mps", self.speed_mps, high=MAX_SPEED_MPS)
        for name in ("speed_mps", "dt_s", "prediction_period_s", "time_cap_s"):
            check_positive(name, getattr(self, name))
        check_number("time_cap_s", self.time_cap_s, high=1e7)
        check_range("robot_radius_m", self.robot_radius_m, 0.0, 10.0)
        check_range("start_spacing_m", self.start_spacing_m, 0.0, 100.0)
        check_range("stop_coverage", self.stop_coverage, 0.0, 1.0)
        if self.stop_coverage == 0.0:
            raise InputError("stop_coverage must be in (0, 1], got 0.0")
        check_choice("start", self.start, START_MODES)
        check_choice("travel", self.travel, TRAVEL_MODES)
        check_int("acbba_max_messages", self.acbba_max_messages, 1, 10_000_000)
        if self.time_cap_s / self.dt_s > MAX_STEPS:
            raise InputError(
                f"time_cap_s / dt_s = {self.time_cap_s:g} / {self.dt_s:g} gives more than {MAX_STEPS:,} steps; "
                f"use dt_s >= {self.time_cap_s / MAX_STEPS:g} s or a shorter time_cap_s"
            )
        ratio = self.prediction_period_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise InputError(
                f"prediction_period_s ({self.prediction_period_s}) must be a whole multiple of "
                f"dt_s ({self.dt_s})"
            )
        if not isinstance(self.snapshot_coverages, (tuple, list)):
            raise InputError(f"snapshot_coverages must be a list of fractions, got {self.snapshot_coverages!r}")
        snaps = tuple(check_number("snapshot_coverages", v) for v in self.snapshot_coverages)
        if any(not 0.0 < v <= 1.0 for v in snaps) or list(snaps) != sorted(set(snaps)):
            raise InputError(
                f"snapshot_coverages must be increasing fractions in (0, 1], got {self.snapshot_coverages!r}"
            )
        object.__setattr__(self, "snapshot_coverages", snaps)
        check_range("frame_period_s", self.frame_period_s, 0.0, 1e6)
        check_range("reward_fallback_weight", self.reward_fallback_weight, 0.0, 1.0)
        check_bool("augment", self.augment)
        check_bool("resolvable_only", self.resolvable_only)
        check_range("stall_window_s", self.stall_window_s, 0.0, 1e6)
        check_positive("stall_window_s", self.stall_window_s)
        check_range("stall_floor_weight", self.stall_floor_weight, 0.0, 1.0)
        check_bool("retire_tasks", self.retire_tasks)
        check_range("retire_travel_factor", self.retire_travel_factor, 1.0, 1e3)
        check_range("retire_min_s", self.retire_min_s, 0.0, 1e6)
        check_range("retire_radius_m", self.retire_radius_m, 0.0, 1e3)
        check_positive("retire_radius_m", self.retire_radius_m)
        check_bool("retire_reached", self.retire_reached)
        check_range("goal_margin", self.goal_margin, 0.0, 10.0)
        if not isinstance(self.sampler, str):
            raise InputError("sampler must be a predictor name, a checkpoint folder or '' (none), "
                             f"got {self.sampler!r}")
        if self.sampler:
            check_predictor_spec(self.sampler)
        check_int("sampler_samples", self.sampler_samples, 1, 256)
        check_range("sampler_from_explored", self.sampler_from_explored, 0.0, 1.0)
        check_range("sampler_below_entropy_bits", self.sampler_below_entropy_bits, 0.0, 1.0)
        from genexplore.mission.plugins import ALLOCATORS

        check_choice("allocator", self.allocator, ALLOCATORS.names())
        if isinstance(self.entropy, str):
            object.__setattr__(self, "entropy", SignalConfig(signal=self.entropy))
        from genexplore.uncertainty.signals import available_signals

        if not isinstance(self.scored_signals, (tuple, list)):
            raise InputError(f"scored_signals must be a list of signal names, got {self.scored_signals!r}")
        for name in self.scored_signals:
            check_choice("scored_signals", name, available_signals())
        object.__setattr__(self, "scored_signals", tuple(self.scored_signals))
        for name, cls in (("lidar", LidarConfig), ("tasks", TaskConfig), ("entropy", SignalConfig),
                          ("acbba", ACBBAConfig), ("network", NetworkConfig)):
            value = getattr(self, name)
            if isinstance(value, dict):
                value = from_dict(cls, value)
                object.__setattr__(self, name, value)
            check_instance(name, value, cls)
        if self.acbba.speed_mps != self.speed_mps:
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

    def with_setting(self, name: str) -> "MissionConfig":
        """This config under the experiment's reward setting ``name`` (:func:`apply_setting`)."""
        return apply_setting(self, name)
