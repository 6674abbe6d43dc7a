"""The task life cycle: a goal held far longer than its travel time, whose reward did not
fall, is retired and its area gets no new task; the paper's settings and the baselines have
it (and goal hysteresis) off."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.mission import MissionConfig, apply_setting
from genexplore.mission.loop import Simulation, TaskLifecycle
from genexplore.mission.world import mission_streams
from genexplore.predictors import load_predictor

from .conftest import mission_config


def test_a_goal_is_stale_after_its_limit_only_while_its_reward_holds():
    life = TaskLifecycle(3.0, 20.0)
    life.watch(0, 7, 0.0, 10.0, 1.0)  # limit max(3 x 10 s, 20 s) = 30 s
    assert life.stale(29.0, {7: 1.0}) == [] and life.watching(0) == 7
    assert life.stale(31.0, {7: 0.97}) == [7]  # fell by < 5 %: no progress
    assert life.watching(0) is None
    life.watch(0, 7, 0.0, 10.0, 1.0)
    assert life.stale(31.0, {7: 0.5}) == []  # the reward fell: the robot is getting somewhere
    life.watch(1, 8, 0.0, 2.0, 1.0)  # a near goal gets the 20 s floor
    assert life.stale(19.0, {8: 1.0}) == [] and life.stale(21.0, {8: 1.0}) == [8]
    life.watch(2, 9, 0.0, float("inf"), 1.0)  # unreachable on the map of then: the floor
    assert life.stale(21.0, {9: 1.0}) == [9]
    life.watch(3, 4, 0.0, 1.0, 1.0)
    assert life.stale(100.0, {5: 1.0}) == [] and life.watching(3) is None  # task 4 left the pool
    life.watch(3, 5, 0.0, 1.0, 1.0)
    life.forget(3)
    assert life.stale(100.0, {5: 1.0}) == []


def test_a_goal_the_robot_comes_no_nearer_to_is_stale_even_if_its_reward_fell():
    life = TaskLifecycle(3.0, 20.0)
    life.watch(0, 7, 0.0, 10.0, 1.0, distance_m=10.0)
    assert life.stale(31.0, {7: 0.5}, {0: 6.0}) == []  # nearer and the reward fell: progress
    assert life.stale(33.5, {7: 0.5}, {0: 5.0}) == []  # still nearing
    assert life.stale(36.0, {7: 0.5}, {0: 5.0}) == [7]  # stopped short of it: retired
    life.watch(0, 7, 0.0, 10.0, 1.0, distance_m=10.0)
    assert life.stale(29.0, {7: 0.5}, {0: 10.0}) == []  # not overdue yet
    assert life.stale(31.0, {7: 0.5}, {0: 10.0}) == [7]  # standing still: retired


def _simulation(town, **kw):
    g = town.grid
    starts = np.array([g.cell_to_world(1, 1), g.cell_to_world(1, 5), g.cell_to_world(5, 1)])
    return Simulation(g, mission_config(**kw), load_predictor("prior"), starts, None,
                      mission_streams(np.random.default_rng(0)).simulation)


def test_a_goal_held_too_long_is_retired_and_not_re_proposed(town):
    sim = _simulation(town)
    sim.sense()
    sim.predict()
    sim.update_uncertainty()
    sim.allocate()
    goals = {r.index: r.queue[0] for r in sim.robots if r.queue}
    assert goals and all(sim.lifecycle.watching(i) == g for i, g in goals.items())
    for robot in sim.robots:  # the robots drop their goals (as an unreachable one is dropped)
        robot.queue = []
    sim.t_s = 1e4  # nobody moved, the map and the rewards are the same: every goal is stale
    last_id = int(sim.pool.ids.max())
    sim.allocate()
    gone = set(goals.values())
    assert sim.pool.removal_counts["retired"] == len(gone)
    assert not gone & set(sim.pool.ids.tolist())
    assert all(not gone & set(r.queue) for r in sim.robots)
    half = sim.cfg.retire_radius_m
    new = sim.pool.positions_m()[sim.pool.ids > last_id]
    assert len(sim.pool.retired_areas_m) >= len(gone)
    for area in sim.pool.retired_areas_m:  # no new task inside a retired area
        assert all(np.abs(p - area).max() >= half for p in new)


def test_without_the_life_cycle_the_same_goals_stay(town):
    sim = _simulation(town, retire_tasks=False)
    sim.sense()
    sim.predict()
    sim.update_uncertainty()
    sim.allocate()
    goals = [r.queue[0] for r in sim.robots if r.queue]
    sim.t_s = 1e4
    sim.allocate()
    assert sim.lifecycle is None and sim.pool.removal_counts["retired"] == 0
    assert set(goals) <= set(sim.pool.ids.tolist())


@pytest.mark.parametrize("setting", ["constant", "visible", "generative-paper", "nearest-frontier",
                                     "coordinated-frontier"])
def test_the_paper_settings_and_the_baselines_have_both_off(setting):
    cfg = apply_setting(MissionConfig(), setting)
    assert cfg.retire_tasks is False and cfg.goal_margin == 0.0
    on = apply_setting(MissionConfig(), "generative")
    assert on.retire_tasks is True and on.goal_margin == 0.0  # hysteresis: off by default (it livelocked a plan)


def test_the_log_counts_retirements_only_when_the_life_cycle_is_on():
    from tests.helpers.missions import tiny_trial

    assert "tasks_retired" in tiny_trial().meta
    assert "tasks_retired" not in tiny_trial(reward="visible", retire_tasks=False).meta


@pytest.mark.parametrize("field,value", [("goal_margin", -0.1), ("goal_margin", 11.0), ("retire_min_s", -1.0),
                                         ("retire_travel_factor", 0.5), ("retire_radius_m", 0.0),
                                         ("retire_tasks", 1), ("retire_reached", "yes")])
def test_bad_life_cycle_fields_are_refused_by_name(field, value):
    with pytest.raises(InputError, match=field):
        MissionConfig(**{field: value})
