"""The stall detector and its reaction, resolvable uncertainty, and the field's baselines as settings."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.mission import MissionConfig, apply_setting, run_trial
from genexplore.mission.loop import StallDetector

from .conftest import mission_config


def test_stall_detector_opens_and_closes_stalls():
    det = StallDetector(window_s=10.0, min_new_cells=100)
    assert not det.update(0.0, 1000, False, True)
    assert not det.update(5.0, 1200, False, True)      # 200 new cells: progress
    assert not det.update(10.0, 1250, False, True)     # 50 new cells: none, 5 s so far
    assert det.update(15.0, 1260, False, True)         # 10 s without progress: stalled
    assert det.update(20.0, 1270, False, True)
    assert not det.update(22.5, 1275, True, True)      # a task reached ends it
    assert det.stalls == [[5.0, 22.5]] and det.closed(30.0) == [(5.0, 22.5)]
    assert not det.update(40.0, 1275, False, False)    # no frontier left: never a stall
    assert det.update(60.0, 1275, False, True) and det.closed(61.0)[-1] == (40.0, 61.0)


def test_paper_settings_turn_the_new_mechanisms_off_and_baselines_pin_their_allocator():
    base = MissionConfig(predictor="prior")
    assert base.allocator == "acbba" and base.resolvable_only and base.stall_floor_weight > 0
    for name in ("constant", "visible", "generative-paper"):
        cfg = apply_setting(base, name)
        assert not cfg.resolvable_only and cfg.stall_floor_weight == 0.0 and cfg.allocator == "acbba"
    gen = apply_setting(base, "generative")
    assert gen.resolvable_only and gen.stall_floor_weight == base.stall_floor_weight
    for name in ("nearest-frontier", "coordinated-frontier"):
        cfg = apply_setting(base, name)
        assert cfg.allocator == name and cfg.reward == "constant"
    with pytest.raises(InputError, match="unknown allocator 'nope'"):
        MissionConfig(allocator="nope")
    with pytest.raises(InputError, match="stall_floor_weight"):
        MissionConfig(stall_floor_weight=2.0)


@pytest.mark.parametrize("setting", ["nearest-frontier", "coordinated-frontier"])
def test_the_baselines_explore_through_the_mission(town, setting):
    cfg = apply_setting(mission_config(time_cap_s=40.0), setting)
    log = run_trial(town, cfg, np.random.default_rng(0))
    assert log.series["explored"].iloc[-1] > log.series["explored"].iloc[0] + 0.2
    assert log.config.allocator == setting and "stalled" in log.series.columns


def test_resolvable_uncertainty_zeroes_enclosed_and_missed_cells(town):
    from genexplore.mission.loop import Simulation
    from genexplore.mission.world import mission_streams
    from genexplore.predictors import load_predictor
    from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN

    cfg = mission_config()
    streams = mission_streams(np.random.default_rng(0))
    sim = Simulation(town.grid, cfg, load_predictor("prior"), np.array([[1.25, 1.25]] * 3), None,
                     streams.simulation)
    cells = np.full(town.grid.shape, FREE, np.uint8)
    cells[10:15, 10:15] = OCCUPIED
    cells[11:14, 11:14] = UNKNOWN          # the inside of a seen wall ring: enclosed
    cells[30:, :] = UNKNOWN                # a big unknown region beyond a frontier: resolvable
    sim.map.cells[:] = cells
    sim.entropy = SimpleNamespace(entropy=np.where(cells == UNKNOWN, 1.0, 0.0))
    field = sim.resolvable_uncertainty(np.array([[1.25, 1.25]]))
    assert (field[11:14, 11:14] == 0).all()
    assert field[35:, :].sum() > 0.9 * (cells[35:, :] == UNKNOWN).sum()
    off = Simulation(town.grid, dataclasses.replace(cfg, resolvable_only=False), load_predictor("prior"),
                     np.array([[1.25, 1.25]] * 3), None, streams.simulation)
    off.entropy = SimpleNamespace(entropy=np.ones(town.grid.shape))
    assert off.resolvable_uncertainty(np.zeros((1, 2))) is off.entropy.entropy


def test_a_stalled_team_is_logged_and_named(town):
    from genexplore.cli.explore_cmd import stall_summary

    log = run_trial(town, mission_config(time_cap_s=30.0, stall_window_s=2.5), np.random.default_rng(1))
    assert "stalled" in log.series.columns and "stalls_s" in log.meta
    line = stall_summary(log)
    assert line.startswith("no stall") or "stalled" in line
    fake = dataclasses.replace(log, meta={**log.meta, "stalls_s": [[10.0, 25.0], [40.0, 45.0]]})
    assert "stalled 2 time(s)" in stall_summary(fake) and "20 s in all, the longest 15 s from t = 10 s" in \
        stall_summary(fake)



def test_the_summary_names_the_life_cycle_only_when_it_ran():
    from types import SimpleNamespace

    from genexplore.cli.explore_cmd import retirement_summary

    assert retirement_summary(SimpleNamespace(meta={})) is None
    line = retirement_summary(SimpleNamespace(meta={"tasks_retired": {"goal_timeout": 2, "areas_reopened": 1}}))
    assert line == ("task life cycle: 2 stale goal(s) retired, 1 retired area(s) reopened after the map there "
                    "changed")
