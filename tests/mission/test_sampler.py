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


class _Scripted:
    """A deterministic predictor that predicts every unknown cell occupied with probability
    ``p_by_call[k]`` at its k-th call (the last value after), so the mean entropy over the
    unknown cells is ``H(p_by_call[k])`` exactly; ``calls`` counts its calls."""

    name = "scripted"
    stochastic = False

    def __init__(self, p_by_call) -> None:
        self.p_by_call = list(p_by_call)
        self.calls = 0

    def predict(self, observed, *, n_samples=1, generator=None):
        cells = observed.cells if hasattr(observed, "cells") else np.asarray(observed)
        p = self.p_by_call[min(self.calls, len(self.p_by_call) - 1)]
        self.calls += 1
        out = np.zeros((n_samples, *cells.shape), np.float32)
        out[:, cells == UNKNOWN] = p
        out[:, cells == 1] = 1.0
        return out


class _Follower(_Spy):
    """The spy sampler, recording at which predictor call it was called."""

    def __init__(self, predictor: _Scripted) -> None:
        super().__init__()
        self.predictor = predictor
        self.at: list[int] = []

    def predict(self, observed, *, n_samples=1, generator=None):
        self.at.append(self.predictor.calls - 1)
        return super().predict(observed, n_samples=n_samples, generator=generator)


# H(0.5) = 1 bit, H(0.99) = 0.081 bits: confident from the 4th prediction (call 3) to the 6th,
# unsure again after (the switch is latched: the sampler keeps running)
_SCRIPT = [0.5, 0.5, 0.5, 0.99, 0.99, 0.99, 0.5]


def _scripted_trial(**overrides):
    from genexplore.mission import run_trial
    from genexplore.world.town import town_from_seed
    from tests.helpers.missions import TINY_TOWN, TINY_TOWN_SEED, tiny_mission

    predictor = _Scripted(_SCRIPT)
    sampler = _Follower(predictor)
    log = run_trial(town_from_seed(TINY_TOWN_SEED, TINY_TOWN), tiny_mission(sampler="prior", **overrides),
                    np.random.default_rng(3), predictor=predictor, sampler=sampler)
    return log, predictor, sampler


def test_the_confidence_switch_fires_at_the_first_confident_prediction_and_stays_on():
    log, predictor, sampler = _scripted_trial(sampler_below_entropy_bits=0.2)
    assert predictor.calls > 6
    assert sampler.at == list(range(3, predictor.calls))  # not before call 3; latched after call 6
    started = log.meta["sampler_started"]
    assert started["t_s"] == log.series["time_s"].iloc[3]  # one logged row per prediction step
    assert started["explored"] == log.series["explored"].iloc[3]
    assert started["mean_entropy_bits"] == pytest.approx(0.0808, abs=1e-4)


def test_the_confidence_switch_never_fires_above_the_predictions_entropy():
    log, predictor, sampler = _scripted_trial(sampler_below_entropy_bits=0.05)
    assert predictor.calls > 6 and sampler.at == []
    assert log.meta["sampler_started"] is None


def test_with_both_switches_set_both_must_hold():
    # without a sampler running the trial is the scripted predictor's alone: its explored
    # shares at each prediction step are those of the switched trial until the switch fires
    base, _, _ = _scripted_trial(sampler_below_entropy_bits=0.05)
    explored = base.series["explored"].to_numpy()
    k = next(i for i in range(5, len(explored)) if explored[i] > explored[i - 1])
    log, predictor, sampler = _scripted_trial(sampler_below_entropy_bits=0.2, sampler_from_explored=explored[k])
    assert sampler.at == list(range(k, predictor.calls))  # confident from call 3, explored from call k
    assert log.meta["sampler_started"]["explored"] == explored[k]
    # and confident only late with the share met early: the entropy decides
    log, predictor, sampler = _scripted_trial(sampler_below_entropy_bits=0.2, sampler_from_explored=explored[1])
    assert sampler.at[0] == 3


def test_the_confidence_switch_is_validated_and_off_by_default():
    assert MissionConfig().sampler_below_entropy_bits == 0.0
    for bad in (-0.1, 1.5, "x", float("nan")):
        with pytest.raises(InputError, match="sampler_below_entropy_bits"):
            MissionConfig(sampler_below_entropy_bits=bad)


def test_without_the_confidence_switch_the_log_has_no_switch_record():
    log, _, sampler = _scripted_trial(sampler_from_explored=0.0)
    assert sampler.at == list(range(len(sampler.at)))  # from the first prediction
    assert "sampler_started" not in log.meta
