"""The joint box reward (``generative-joint``) on hand-made samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from genexplore.allocation.rewards import (
    JointBoxReward,
    available_rewards,
    joint_box_entropy,
    make_reward,
    outcome_groups,
)
from genexplore.core.errors import InputError
from genexplore.world.grid import OccupancyGrid

RES = 0.5  # 10 m box = 21 x 21 cells


def _unknown_map(n: int = 41) -> OccupancyGrid:
    return OccupancyGrid(np.zeros((n, n), np.uint8), RES, (0.0, 0.0))


def _centre(n: int = 41) -> np.ndarray:
    return np.array([[(n // 2 + 0.5) * RES, (n // 2 + 0.5) * RES]])


def _samples(k: int, n: int = 41) -> np.ndarray:
    return np.zeros((k, n, n), np.float32)


def test_registered_beside_the_others_and_off_by_default():
    assert "generative-joint" in available_rewards()
    assert available_rewards()[:3] == ("constant", "visible", "generative")
    from genexplore.mission import MissionConfig

    assert MissionConfig().reward == "generative"
    assert make_reward("generative-joint").needs_samples


def test_one_building_counts_once_by_its_split_not_by_its_cell_count():
    grid, pos = _unknown_map(), _centre()
    box_cells = 21 * 21
    reward = JointBoxReward()
    two = _samples(2)
    two[0, 18:24, 18:24] = 1.0  # a 6 x 6 building (36 cells, 8 % of the box) in one sample only
    # the samples' outcomes agree on 92 % of the box, so they are one group: nothing is uncertain
    assert reward(grid, None, pos, samples=two)[0] == 0.0
    big = _samples(2)
    big[0, 16:26, 16:26] = 1.0  # a 10 x 10 building (100 cells, 23 % of the box)
    value = reward(grid, None, pos, samples=big)[0]
    assert value == pytest.approx(1.0 * 100 / box_cells)  # 1 bit of outcome, over its 100 cells
    # the per-cell entropy of the mean would count the 36-cell building 36 times; here the same
    # cells scattered as noise over the box (each sample differs from the other by 8 %) count 0
    noise = _samples(2)
    rng = np.random.default_rng(0)
    flat = rng.choice(box_cells, 36, replace=False)
    noise[0, 10 + flat // 21, 10 + flat % 21] = 1.0
    assert reward(grid, None, pos, samples=noise)[0] == 0.0
    # two buildings that come and go together are one split: one bit over both
    pair = _samples(2)
    pair[0, 10:20, 10:16] = 1.0
    pair[0, 22:30, 22:30] = 1.0
    assert reward(grid, None, pos, samples=pair)[0] == pytest.approx(1.0 * (60 + 64) / box_cells)


def test_group_sizes_set_the_bits_and_identical_or_single_samples_give_zero():
    grid, pos = _unknown_map(), _centre()
    four = _samples(4)
    four[0, 16:26, 16:26] = 1.0  # present in 1 of 4 samples
    h = -(0.25 * math.log2(0.25) + 0.75 * math.log2(0.75))
    assert JointBoxReward()(grid, None, pos, samples=four)[0] == pytest.approx(h * 100 / 441 / 2.0)
    four[1, 16:26, 16:26] = 1.0  # 2 of 4: one full bit
    assert JointBoxReward()(grid, None, pos, samples=four)[0] == pytest.approx(1.0 * 100 / 441 / 2.0)
    same = np.repeat(four[:1], 3, axis=0)
    assert JointBoxReward()(grid, None, pos, samples=same)[0] == 0.0
    assert JointBoxReward()(grid, None, pos, samples=four[:1])[0] == 0.0  # K = 1


def test_known_cells_are_not_part_of_the_outcome():
    cells = np.zeros((41, 41), np.uint8)
    cells[16:26, 16:26] = 2  # the building's cells are observed already (occupied)
    grid = OccupancyGrid(cells, RES, (0.0, 0.0))
    big = _samples(2)
    big[0, 16:26, 16:26] = 1.0  # a sample that disagrees only where the map is known
    assert JointBoxReward()(grid, None, _centre(), samples=big)[0] == 0.0


def test_grouping_is_first_come_and_threshold_inclusive():
    outcomes = np.array([[0] * 10, [1] + [0] * 9, [1] * 5 + [0] * 5, [1] * 5 + [0] * 5], bool)
    assert outcome_groups(outcomes, 0.9).tolist() == [0, 0, 1, 1]
    bits, dis = joint_box_entropy(outcomes.reshape(4, 1, 10).astype(float), np.ones((1, 10), bool),
                                  np.array([0]), np.array([1]), np.array([0]), np.array([10]))
    assert bits[0] == pytest.approx(1.0) and dis[0] == 5


def test_refuses_missing_or_misshapen_samples_and_bad_options():
    grid, pos = _unknown_map(), _centre()
    with pytest.raises(InputError, match="needs the step's predicted samples"):
        JointBoxReward()(grid, None, pos)
    with pytest.raises(InputError, match="samples must be"):
        JointBoxReward()(grid, None, pos, samples=np.zeros((2, 5, 5)))
    with pytest.raises(InputError, match="agreement"):
        JointBoxReward(agreement=1.5)
    assert JointBoxReward()(grid, None, np.zeros((0, 2)), samples=_samples(2)).shape == (0,)


def test_fallback_keeps_robots_moving_where_the_samples_agree():
    grid, pos = _unknown_map(), _centre()
    value = JointBoxReward(fallback_weight=0.5)(grid, None, pos, samples=_samples(2))[0]
    assert 0.0 < value <= 1.0


def test_a_mission_gives_the_reward_its_samples():
    from tests.helpers.missions import tiny_trial

    # without the samples the reward refuses to run (test above), so a finished trial shows the
    # loop passes them
    log = tiny_trial(reward="generative-joint", n_samples=2, time_cap_s=5.0, scored_signals=())
    assert log.config.reward == "generative-joint" and log.config.n_samples == 2 and len(log.series) > 0
