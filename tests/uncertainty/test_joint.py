"""The joint box signal: one story per group of samples, counted once per box."""

import numpy as np
import pytest

from genexplore.uncertainty.joint import JOINT_BOX_CELLS, JointBoxEntropy, joint_box_entropy, outcome_groups
from genexplore.uncertainty.signals import make_signal
from genexplore.world.grid import CellState


def _field(pred, obs):
    s = make_signal("joint-box", obs.shape)
    assert type(s) is JointBoxEntropy
    s.update(pred, obs)
    return s.entropy


def test_a_building_drawn_by_half_the_samples_is_one_bit_on_its_cells_only():
    b = JOINT_BOX_CELLS
    obs = np.zeros((2 * b, 2 * b), np.uint8)
    obs[:, b:] = CellState.FREE  # the right half known: no box there
    pred = np.zeros((4, 2 * b, 2 * b))
    pred[:2, 2:12, 2:12] = 0.9  # samples 0 and 1 draw a 10 x 10 building in the first box
    e = _field(pred, obs)
    assert np.allclose(e[2:12, 2:12], 1.0)  # two stories, twice each: 1 bit, on the building
    assert e.sum() == pytest.approx(100.0)  # nothing elsewhere, not the agreeing cells
    assert np.all(e[:, b:] == 0.0)


def test_small_disagreements_agree_and_one_sample_alone_is_its_own_group():
    b = JOINT_BOX_CELLS
    obs = np.zeros((b, b), np.uint8)
    pred = np.zeros((4, b, b))
    pred[0, 0:3, 0:3] = 1.0  # 9 of 400 cells: the samples still agree on >= 90 %
    assert np.all(_field(pred, obs) == 0.0)
    pred[3, 5:15, 5:15] = 1.0  # 100 cells: sample 3 tells another story (1 of 4)
    e = _field(pred, obs)
    h = -(0.75 * np.log2(0.75) + 0.25 * np.log2(0.25))
    # the groups' first members (samples 0 and 3) differ on sample 3's building and on sample 0's
    # nine cells: both are where the two stories differ
    assert np.allclose(e[5:15, 5:15], h) and np.allclose(e[0:3, 0:3], h) and np.count_nonzero(e) == 109


def test_one_sample_gives_nothing_and_the_prior_is_one_bit():
    obs = np.zeros((30, 30), np.uint8)
    s = make_signal("joint-box", obs.shape)
    assert np.all(s.entropy == 1.0)
    s.update(np.ones((1, 30, 30)) * 0.8, obs)
    assert np.all(s.entropy == 0.0)


def test_the_reward_and_the_signal_use_the_same_groups():
    rng = np.random.default_rng(2)
    b = JOINT_BOX_CELLS
    pred = (rng.random((4, b, b)) < 0.5).astype(float)
    unknown = np.ones((b, b), bool)
    bits, disagree = joint_box_entropy(pred, unknown, [0], [b], [0], [b])
    ids = outcome_groups(pred.reshape(4, -1) >= 0.5, 0.9)
    assert len(set(ids.tolist())) == 4 and bits[0] == pytest.approx(2.0)
    e = _field(pred, np.zeros((b, b), np.uint8))
    assert np.count_nonzero(e) == disagree[0] and np.allclose(e[e > 0], 2.0)
