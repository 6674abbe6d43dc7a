"""A config whose ``"predictor"`` is a list is refused with one line, never with
``TypeError: unhashable type``."""

from __future__ import annotations

import json

import pytest

from genexplore.core.config import check_choice, from_dict
from genexplore.core.errors import InputError


def test_experiment_config_with_a_list_predictor_refused():
    from genexplore.experiment.config import ExperimentConfig

    with pytest.raises(InputError, match=r"predictor must be a name or a checkpoint folder, "
                                         r"got \['lama'\]"):
        from_dict(ExperimentConfig, {"mission": {"predictor": ["lama"]}})
    with pytest.raises(InputError, match="unknown reward"):
        from_dict(ExperimentConfig, {"mission": {"reward": ["visible"]}})


def test_check_choice_refuses_unhashable_values():
    with pytest.raises(InputError, match=r"unknown predictor \['lama'\]; allowed: a, b"):
        check_choice("predictor", ["lama"], {"a": 1, "b": 2})


def test_checkpoint_config_with_a_list_predictor_refused(tmp_path):
    from genexplore.predictors.base import CHECKPOINT_FORMAT, CONFIG_NAME, MapPredictor

    (tmp_path / CONFIG_NAME).write_text(
        json.dumps({"format": CHECKPOINT_FORMAT, "predictor": ["lama"]}))
    with pytest.raises(InputError, match="predictor"):
        MapPredictor.from_pretrained(tmp_path)
