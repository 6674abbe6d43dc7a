"""Shared fixtures of the mission tests: a tiny town, one short trial, a predictor that must not run."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.mission import MissionConfig, run_trial
from genexplore.world.town import TownConfig, town_from_seed

TINY = TownConfig(size_m=(30.0, 30.0), n_buildings=(2, 4), building_width_m=(5.0, 8.0),
                  building_depth_m=(4.0, 7.0))


@pytest.fixture(scope="module")
def town():
    return town_from_seed((1, 0), TINY)


def mission_config(**kw) -> MissionConfig:
    base = dict(predictor="prior", reward="generative", time_cap_s=15.0, dt_s=0.5,
                snapshot_coverages=(0.2, 0.35))
    base.update(kw)
    return MissionConfig(**base)


@pytest.fixture(scope="module")
def log(town):
    return run_trial(town, mission_config(time_cap_s=20.0, frame_period_s=5.0), np.random.default_rng(3))


class Exploding:
    """A predictor that fails if it is ever asked: proves errors come before any work."""

    name = "exploding"

    def predict(self, *args, **kwargs):  # pragma: no cover - must never run
        raise AssertionError("predictor called before input validation")


