"""MissionConfig: a value valid by itself, every bad field named."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.mission import MissionConfig, run_trial

from .conftest import mission_config as _config


# -- config ---------------------------------------------------------------------------------
def test_unknown_reward_lists_allowed():
    with pytest.raises(ValueError, match="allowed: constant, visible, generative"):
        MissionConfig(reward="mutual-information", predictor="prior")


def test_unknown_predictor_is_refused_where_it_is_loaded(town):
    cfg = MissionConfig(predictor="nope")  # a config is valid whatever the file system holds
    assert MissionConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match=r"unknown predictor 'nope'.*prior"):
        run_trial(town, cfg, np.random.default_rng(0))


@pytest.mark.parametrize("value", ["", None, ["prior"], 3])
def test_predictor_must_be_a_non_empty_string(value):
    with pytest.raises(ValueError, match="predictor"):
        MissionConfig(predictor=value)


def test_numpy_integers_pass_and_bools_do_not():
    assert MissionConfig(n_robots=np.int64(2), predictor="prior").n_robots == 2
    with pytest.raises(ValueError, match="n_robots"):
        MissionConfig(n_robots=True, predictor="prior")


def test_absurd_speed_is_refused():
    with pytest.raises(ValueError, match="speed_mps"):
        MissionConfig(speed_mps=1e9, predictor="prior")


@pytest.mark.parametrize("field,value", [("dt_s", 0.0), ("speed_mps", -1.0), ("n_robots", 0),
                                         ("prediction_period_s", 1.1), ("stop_coverage", 1.5),
                                         ("snapshot_coverages", (0.5, 0.2)), ("n_samples", 0)])
def test_bad_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        _config(**{field: value})


def test_acbba_speed_follows_mission_speed():
    cfg = _config(speed_mps=2.5)
    assert cfg.acbba.speed_mps == 2.5


def test_config_round_trips_through_dict():
    cfg = _config(reward="visible", speed_mps=1.5)
    assert MissionConfig.from_dict(cfg.to_dict()) == cfg


