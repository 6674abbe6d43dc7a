"""The experiment config: round trip, refusals naming the field, the dict a resume compares."""

from __future__ import annotations

import json

import pytest

from genexplore.core.errors import InputError
from genexplore.experiment.config import ExperimentConfig
from genexplore.mission import MissionConfig


def _config(**kw) -> ExperimentConfig:
    base = dict(rewards=("visible", "generative"), trials=2, seed=7, mission=MissionConfig(predictor="prior"))
    return ExperimentConfig(**{**base, **kw})


def test_config_round_trip():
    cfg = _config()
    assert ExperimentConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    maps = _config(trials=1, maps=("a.npz",), map_digests=("d",), large_maps="downscale")
    assert ExperimentConfig.from_dict(json.loads(json.dumps(maps.to_dict()))) == maps


def test_bad_fields_are_refused_by_name():
    with pytest.raises(InputError, match="reward"):
        _config(rewards=("visible", "random"))
    with pytest.raises(InputError, match="trials"):
        _config(trials=0)
    with pytest.raises(InputError, match="trials must equal the number of maps"):
        _config(maps=("a.npz",), map_digests=("d",))
    with pytest.raises(InputError, match="map_digests"):
        _config(trials=1, maps=("a.npz",))


def test_a_town_experiment_stores_no_map_fields():
    """A town experiment's experiment.json is the one written before maps existed, so an older
    folder still resumes."""
    keys = {"maps", "map_digests", "large_maps"}
    assert not keys & set(_config().to_dict())
    assert keys <= set(_config(trials=1, maps=("a.npz",), map_digests=("d",)).to_dict())


def test_the_animated_trial_defaults_to_generative():
    assert _config().animate_reward == "generative"
    assert _config(rewards=("constant", "visible")).animate_reward == "constant"
    only = _config(animate_trial=1)
    assert only.mission_for("generative", 1).frame_period_s == only.frame_period_s
    assert only.mission_for("generative", 0).frame_period_s == 0.0
    assert only.mission_for("visible", 1).frame_period_s == 0.0
