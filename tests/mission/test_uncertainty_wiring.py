"""The uncertainty signal in the mission: which signal drives the reward, what the snapshots
hold, the paper's literal setting, and robots that never idle on a zero signal."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from genexplore.allocation.tasks import TaskConfig
from genexplore.mission import (
    DEFAULT_SIGNAL,
    SCORED_SIGNALS,
    MissionConfig,
    apply_setting,
    available_settings,
    run_trial,
)
from genexplore.uncertainty.signals import SignalConfig
from genexplore.world.grid import FREE, OccupancyGrid

from .conftest import mission_config as _config


def test_entropy_may_be_given_as_a_signal_name():
    cfg = MissionConfig(predictor="prior", entropy="stream")
    assert cfg.entropy == SignalConfig(signal="stream")
    assert MissionConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="signal"):
        MissionConfig(predictor="prior", entropy="bogus")


def test_default_is_the_measured_method_and_paper_is_one_setting_away():
    cfg = MissionConfig(predictor="prior")
    assert cfg.entropy.signal == DEFAULT_SIGNAL and cfg.tasks.uncertainty_tasks and cfg.tasks.frontier_split
    assert cfg.reward_fallback_weight > 0
    paper = apply_setting(cfg, "generative-paper")
    assert paper.reward == "generative" and paper.entropy.signal == "paper"
    assert paper.tasks == TaskConfig() and paper.reward_fallback_weight == 0.0
    for base in ("constant", "visible"):
        pinned = apply_setting(cfg, base)
        assert pinned.reward == base and pinned.tasks == TaskConfig() and pinned.entropy.signal == "paper"
    assert apply_setting(cfg, "generative") == cfg
    assert {"constant", "visible", "generative", "generative-paper"} <= set(available_settings())
    with pytest.raises(ValueError, match="reward setting"):
        apply_setting(cfg, "nope")


def test_settings_keep_fields_no_preset_sets():
    cfg = dataclasses.replace(MissionConfig(predictor="prior"),
                              tasks=dataclasses.replace(MissionConfig().tasks, n_initial=7))
    assert apply_setting(cfg, "visible").tasks.n_initial == 7


@pytest.mark.parametrize("signal", ["paper", "predictive", "stream", "oracle"])
def test_the_logged_entropy_is_the_signal_that_drove_the_reward(town, signal):
    cfg = _config(entropy=signal, snapshot_coverages=(0.2,), time_cap_s=15.0, scored_signals=SCORED_SIGNALS)
    log = run_trial(town, cfg, np.random.default_rng(1))
    snap = log.snapshots["0.20"]
    assert np.array_equal(snap["entropy"], snap[f"signal/{signal}"])
    assert set(f"signal/{n}" for n in SCORED_SIGNALS) <= set(snap)  # the prior batches: samples too
    unknown = snap["cells"] == 0
    assert np.all(snap["entropy"][~unknown] == 0)
    if signal == "oracle":  # the error of the latest prediction against the truth, exactly
        wrong = (snap["prediction"] >= 0.5) != (log.truth == 2)
        assert np.array_equal(snap["entropy"] > 0, wrong & unknown)


def test_scoring_the_signals_does_not_change_the_trial(town):
    cfg = _config(snapshot_coverages=(0.2, 0.35), scored_signals=SCORED_SIGNALS)
    a = run_trial(town, cfg, np.random.default_rng(2))
    b = run_trial(town, dataclasses.replace(cfg, scored_signals=()), np.random.default_rng(2))
    assert a.series.equals(b.series) and np.array_equal(a.trajectory_m, b.trajectory_m)
    assert "signal/paper" in a.snapshots["0.20"] and "signal/paper" not in b.snapshots["0.20"]


def test_the_signals_are_scored_only_when_asked(town):
    assert MissionConfig().scored_signals == ()
    log = run_trial(town, _config(snapshot_coverages=(0.2,), time_cap_s=15.0), np.random.default_rng(2))
    snap = log.snapshots["0.20"]
    assert "entropy" in snap and not any(k.startswith("signal/") for k in snap)


def _open_field():
    cells = np.full((60, 60), FREE, dtype=np.uint8)
    return OccupancyGrid(cells, 0.5)


def test_a_zero_signal_still_ends_the_exploration_with_the_floor():
    # an all-free world and the all-free prior: the oracle (the prediction's errors) is zero
    # everywhere, so only the visible-entropy floor keeps the robots bidding
    base = MissionConfig(predictor="prior", reward="generative", entropy="oracle", time_cap_s=60.0,
                         tasks=TaskConfig(), snapshot_coverages=(0.5,))
    with_floor = run_trial(_open_field(), base, np.random.default_rng(0))
    without = run_trial(_open_field(), dataclasses.replace(base, reward_fallback_weight=0.0, stall_floor_weight=0.0),
                        np.random.default_rng(0))
    moved = lambda log: float(np.abs(np.diff(log.trajectory_m, axis=0)).sum())  # noqa: E731
    assert moved(without) == 0.0  # ACBBA bids on nothing worth 0: the team idles
    assert moved(with_floor) > 20.0
    assert with_floor.series["explored"].iloc[-1] > without.series["explored"].iloc[-1]
    # with no floor but the stall reaction, the idle team is a stalled one: after the stall
    # window the floor is raised and it moves (and the log says when it was stalled)
    rescued = run_trial(_open_field(), dataclasses.replace(base, reward_fallback_weight=0.0),
                        np.random.default_rng(0))
    window = rescued.config.stall_window_s
    assert rescued.series["stalled"].any() and rescued.meta["stalls_s"][0][0] == 0.0
    steps_before = int(window / rescued.config.dt_s)
    assert float(np.abs(np.diff(rescued.trajectory_m[:steps_before], axis=0)).sum()) == 0.0
    assert moved(rescued) > 10.0


def test_augment_feeds_eight_predictions(town):
    cfg = _config(entropy="samples", augment=True, snapshot_coverages=(0.2,), time_cap_s=5.0,
                  scored_signals=SCORED_SIGNALS)
    log = run_trial(town, cfg, np.random.default_rng(3))
    assert np.array_equal(log.snapshots["0.20"]["entropy"], log.snapshots["0.20"]["signal/samples"])
