"""MissionConfig.sampler: a second predictor's samples feed the signal; the map stays the predictor's."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.mission import MissionConfig
from genexplore.world.grid import UNKNOWN
from tests.helpers.missions import tiny_trial


class _Spy:
    """A sampler that predicts unknown cells occupied with probability 0.5 + 0.1 * k (sample k)
    and records the explored share at each call."""

    name = "spy"
    stochastic = True

    def __init__(self) -> None:
        self.calls: list[int] = []

    def predict(self, observed, *, n_samples=1, generator=None):
        cells = observed.cells if hasattr(observed, "cells") else np.asarray(observed)
        self.calls.append(int(n_samples))
        out = np.zeros((n_samples, *cells.shape), np.float32)
        for k in range(n_samples):
            out[k][cells == UNKNOWN] = 0.5 + 0.1 * k
        out[:, cells == 1] = 1.0
        return out


def test_config_validates_the_sampler_fields():
    with pytest.raises(InputError, match="sampler_samples"):
        MissionConfig(sampler="prior", sampler_samples=0)
    with pytest.raises(InputError, match="sampler_from_explored"):
        MissionConfig(sampler_from_explored=1.5)
    with pytest.raises(InputError, match="sampler"):
        MissionConfig(sampler=3)
    assert MissionConfig().sampler == ""


def test_with_a_sampler_the_map_stays_the_predictor_s_and_the_signal_moves(monkeypatch):
    import genexplore.mission.trial as trial_mod

    base = tiny_trial()
    spy = _Spy()
    original = trial_mod.Simulation

    def with_spy(*args, **kwargs):
        kwargs["sampler"] = spy
        return original(*args, **kwargs)

    monkeypatch.setattr(trial_mod, "Simulation", with_spy)
    sampled = tiny_trial(sampler="prior", sampler_samples=3)
    assert spy.calls and set(spy.calls) == {3}
    # the first prediction step is before any move: the same predicted map, so the same
    # accuracy; the signal differs (the spy's 0.5-0.7 against the prior's 0)
    a, b = base.series, sampled.series
    assert a["pred_acc_observable"].iloc[0] == b["pred_acc_observable"].iloc[0]
    first = min(base.snapshots)
    snap_a, snap_b = base.snapshots[first], sampled.snapshots[first]
    assert not np.array_equal(snap_a["entropy"], snap_b["entropy"])


def test_sampler_waits_for_its_explored_share(monkeypatch):
    import genexplore.mission.trial as trial_mod

    spy = _Spy()
    original = trial_mod.Simulation
    made = []

    def with_spy(*args, **kwargs):
        kwargs["sampler"] = spy
        sim = original(*args, **kwargs)
        made.append(sim)
        return sim

    monkeypatch.setattr(trial_mod, "Simulation", with_spy)
    log = tiny_trial(sampler="prior", sampler_from_explored=0.3)
    n_pred = len(log.series["time_s"])  # upper bound on the prediction steps
    assert 0 < len(spy.calls) < n_pred
