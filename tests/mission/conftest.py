"""Shared fixtures of the mission tests: a tiny town, one short trial, a predictor that must not run."""

from __future__ import annotations

import pytest

from genexplore.mission import MissionConfig
from genexplore.world.town import town_from_seed
from tests.helpers.missions import TINY_TOWN as TINY
from tests.helpers.missions import tiny_trial


@pytest.fixture(scope="module")
def town():
    return town_from_seed((1, 0), TINY)


def mission_config(**kw) -> MissionConfig:
    base = dict(predictor="prior", reward="generative", time_cap_s=15.0, dt_s=0.5,
                snapshot_coverages=(0.2, 0.35))
    base.update(kw)
    return MissionConfig(**base)


@pytest.fixture(scope="module")
def log():
    return tiny_trial()


class Exploding:
    """A predictor that fails if it is ever asked: proves errors come before any work."""

    name = "exploding"

    def predict(self, *args, **kwargs):  # pragma: no cover - must never run
        raise AssertionError("predictor called before input validation")


