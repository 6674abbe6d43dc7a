"""The team-size sweep's limits and per-size configs (its runs are tested through the CLI)."""

from __future__ import annotations

import dataclasses

import pytest

from genexplore.core.errors import InputError
from genexplore.experiment.config import ExperimentConfig
from genexplore.experiment.sweep import MAX_ROBOTS, check_team_sizes, sweep_configs, sweep_dir
from genexplore.mission import MissionConfig


def test_explore_and_experiment_share_the_team_size_limit():
    from genexplore.cli.explore_cmd import MAX_ROBOTS as EXPLORE_MAX

    assert EXPLORE_MAX == MAX_ROBOTS == 30


def test_team_sizes_are_distinct_sorted_and_in_range():
    assert check_team_sizes([5, 1, 3]) == (1, 3, 5)
    for bad, match in (([], "at least one"), ([3, 3], "must not repeat"), ([0], "robots"),
                       ([MAX_ROBOTS + 1], "robots")):
        with pytest.raises(InputError, match=match):
            check_team_sizes(bad)


def test_sweep_configs_change_only_the_team_size(tmp_path):
    base = ExperimentConfig(rewards=("visible",), trials=2, seed=3, mission=MissionConfig(predictor="prior"))
    configs = sweep_configs(base, (3, 1))
    assert list(configs) == [1, 3]
    for n, config in configs.items():
        assert config.mission.n_robots == n
        assert dataclasses.replace(config, mission=base.mission) == base
    assert sweep_dir(tmp_path, 3) == tmp_path / "robots-3"
