"""The experiment's configuration: which reward settings, how many trials, on which towns or maps.

An :class:`ExperimentConfig` is a value, valid or not by itself: it names its reward settings
(checked against :func:`genexplore.mission.available_settings`), the base seed that makes trial
``i`` the town of seed ``(seed, i)`` (or the map file ``maps[i]``), and the mission every
setting runs.  It is stored in an experiment folder's ``experiment.json`` under
:data:`EXPERIMENT_FORMAT` (and, as a sweep's base config, in ``sweep.json`` under
:data:`SWEEP_FORMAT`) and compared with the config of a rerun, which is refused when they
differ; so its dict form must not change for a config that did not (see
:meth:`ExperimentConfig.to_dict`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from genexplore.core.config import check_choice, check_int, check_positive, from_dict, to_dict
from genexplore.core.errors import InputError
from genexplore.mission import MissionConfig, available_settings
from genexplore.world.town import TownConfig

EXPERIMENT_FORMAT = "genexplore-experiment-v1"
SWEEP_FORMAT = "genexplore-sweep-v1"

#: One trial of the experiment: (reward setting, trial index).
Job = tuple[str, int]

@dataclass(frozen=True)
class ExperimentConfig:
    """The reward settings, the number of trials, the base seed and the per-trial configs.

    ``rewards`` names reward settings (:func:`genexplore.mission.available_settings`: the
    registered rewards and ``generative-paper``, the paper's literal belief and task set); each
    runs on ``mission`` with the fields its setting pins (:func:`genexplore.mission.apply_setting`),
    so ``mission.reward`` is ignored.  ``animate_reward`` and
    ``animate_trial`` name the trial whose animation frames are recorded (every
    ``frame_period_s``); the default reward is ``generative`` when it is run, else the first.
    ``maps`` (with one ``map_digests`` entry each, :func:`genexplore.experiment.maps.grid_digest`)
    replaces the towns by map files, trial ``i`` exploring ``maps[i]`` (``trials`` must equal
    their number), with the predictor at its training resolution
    (:class:`~genexplore.predictors.resampled.ResampledPredictor`, ``large_maps``: how a map
    larger than the model's input is predicted).
    """

    rewards: tuple[str, ...] = ("constant", "visible", "generative")
    trials: int = 10
    seed: int = 0
    mission: MissionConfig = field(default_factory=MissionConfig)
    town: TownConfig = field(default_factory=TownConfig)
    animate_reward: str | None = None
    animate_trial: int = 0
    frame_period_s: float = 2.5
    maps: tuple[str, ...] = ()
    map_digests: tuple[str, ...] = ()
    large_maps: str = "tile"

    def __post_init__(self) -> None:
        rewards = tuple(self.rewards)
        if not rewards:
            raise InputError(f"rewards must name at least one of: {', '.join(available_settings())}")
        for r in rewards:
            check_choice("reward", r, available_settings())
        if len(set(rewards)) != len(rewards):
            raise InputError(f"rewards must not repeat, got {', '.join(rewards)}")
        object.__setattr__(self, "rewards", rewards)
        check_int("trials", self.trials, 1, 100_000)
        check_int("seed", self.seed, 0)
        if not isinstance(self.mission, MissionConfig):
            raise InputError(f"mission must be a MissionConfig, got {type(self.mission).__name__}")
        if not isinstance(self.town, TownConfig):
            raise InputError(f"town must be a TownConfig, got {type(self.town).__name__}")
        if self.animate_reward is None:
            object.__setattr__(self, "animate_reward", "generative" if "generative" in rewards else rewards[0])
        check_choice("animate_reward", self.animate_reward, rewards)
        check_int("animate_trial", self.animate_trial, 0, self.trials - 1)
        check_positive("frame_period_s", self.frame_period_s)
        maps = tuple(str(m) for m in self.maps)
        digests = tuple(str(d) for d in self.map_digests)
        object.__setattr__(self, "maps", maps)
        object.__setattr__(self, "map_digests", digests)
        if maps and len(maps) != self.trials:
            raise InputError(f"trials must equal the number of maps ({len(maps)}): each trial is one map, "
                             f"got trials={self.trials}")
        if len(digests) != len(maps):
            raise InputError(f"map_digests must give one digest per map ({len(maps)}), got {len(digests)}")
        from genexplore.predictors.resampled import LARGE_MODES

        check_choice("large_maps", self.large_maps, LARGE_MODES)

    def jobs(self) -> list[Job]:
        """Every (reward, trial) pair, trial-major so partial results cover all rewards."""
        return [(r, i) for i in range(self.trials) for r in self.rewards]

    def mission_for(self, reward: str, trial: int) -> MissionConfig:
        animate = reward == self.animate_reward and trial == self.animate_trial
        return dataclasses.replace(self.mission.with_setting(reward),
                                   frame_period_s=self.frame_period_s if animate else 0.0)

    def to_dict(self) -> dict[str, Any]:
        """The config as a dict; ``maps``, ``map_digests`` and ``large_maps`` only when maps are
        given, so that a town experiment's ``experiment.json`` is the one written before maps
        existed (and an older folder still resumes)."""
        out = to_dict(self)
        if not self.maps:
            for key in ("maps", "map_digests", "large_maps"):
                out.pop(key)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ExperimentConfig":
        return from_dict(cls, data)

