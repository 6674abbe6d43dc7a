"""Cells the rays of a scan missed: unknown, in range and on a clear line from the sensor."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.robot.lidar import Lidar, LidarConfig, missed_unknown
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN


def _room(n=300):
    truth = np.full((n, n), FREE, np.uint8)
    truth[0, :] = truth[-1, :] = truth[:, 0] = truth[:, -1] = OCCUPIED
    return truth


def test_the_gaps_between_rays_are_missed_and_nothing_hidden_is():
    truth = _room()
    truth[150:170, 200:202] = OCCUPIED  # a wall east of the sensor, inside the range
    obs = np.zeros_like(truth)
    Lidar(LidarConfig(10.0, 360), 0.1).scan(truth, 15.0, 15.0, obs)
    rr, cc = np.mgrid[:300, :300]
    in_range = np.hypot(rr + 0.5 - 150, cc + 0.5 - 150) < 99
    gaps = (obs == UNKNOWN) & in_range & (cc < 200)
    assert gaps.sum() > 1000  # 360 rays at 0.1 m leave slivers beyond ~5.7 m
    missed = missed_unknown(obs, np.array([150.0]), np.array([150.0]), 100.0)
    # every sliver cell in front of the wall is missed, the cells behind the wall are not
    assert missed[gaps].mean() > 0.99
    behind = (obs == UNKNOWN) & (cc > 203) & (rr > 152) & (rr < 168) & in_range
    assert behind.sum() > 0 and not missed[behind].any()
    assert not missed[obs != UNKNOWN].any()


def test_missed_cells_accumulate_and_points_off_free_cells_are_skipped():
    truth = _room(120)
    obs = np.zeros_like(truth)
    Lidar(LidarConfig(10.0, 90), 0.1).scan(truth, 6.0, 6.0, obs)
    out = np.zeros(obs.shape, bool)
    first = missed_unknown(obs, np.array([60.0]), np.array([60.0]), 50.0, out)
    assert first is out and out.sum() > 0
    n = out.sum()
    missed_unknown(obs, np.array([0.5]), np.array([0.5]), 50.0, out)  # on a wall: nothing
    assert out.sum() == n
    with pytest.raises(InputError, match="out must be a boolean array"):
        missed_unknown(obs, np.array([60.0]), np.array([60.0]), 50.0, np.zeros((3, 3), bool))
    with pytest.raises(InputError, match="same size"):
        missed_unknown(obs, np.array([60.0, 1.0]), np.array([60.0]), 50.0)
