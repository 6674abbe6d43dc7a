"""Lidar: occlusion, range, diagonal gaps, fusion into team/robot maps, visible-unknown counts."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.robot.lidar import Lidar, LidarConfig, count_visible_unknown, visible_mask
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN

RES = 0.5


def free_map(n_rows: int = 40, n_cols: int = 40) -> np.ndarray:
    return np.full((n_rows, n_cols), FREE, dtype=np.uint8)


def xy_of(row_f: float, col_f: float) -> tuple[float, float]:
    return col_f * RES, row_f * RES


def test_wall_occludes_cells_behind_it():
    truth = free_map()
    truth[5:36, 20] = OCCUPIED  # a vertical wall
    observed = np.zeros_like(truth)
    lidar = Lidar(LidarConfig(range_m=10.0, n_rays=360), RES)
    lidar.scan(truth, *xy_of(20.5, 10.5), observed)
    # the wall cell straight ahead is seen as occupied, the cells in front of it as free
    assert observed[20, 20] == OCCUPIED
    assert np.all(observed[20, 11:20] == FREE)
    assert observed[20, 10] == FREE  # the sensor's own cell
    # nothing behind the wall is seen in the cone it blocks
    assert np.all(observed[15:26, 21:] == UNKNOWN)
    # no known cell contradicts the truth
    known = observed != UNKNOWN
    assert np.array_equal(observed[known], truth[known])


def test_range_limit_along_the_axes():
    truth = free_map()
    observed = np.zeros_like(truth)
    Lidar(LidarConfig(range_m=5.0, n_rays=360), RES).scan(truth, *xy_of(20.5, 20.5), observed)
    # 10 cells of range from a cell centre: cells entered at 0.5 .. 9.5 cells are seen
    assert np.all(observed[20, 10:31] == FREE)
    assert np.all(observed[10:31, 20] == FREE)
    assert observed[20, 31] == UNKNOWN and observed[20, 9] == UNKNOWN
    assert observed[31, 20] == UNKNOWN and observed[9, 20] == UNKNOWN


def test_open_map_sees_the_whole_disc_and_nothing_beyond():
    truth = free_map()
    observed = np.zeros_like(truth)
    r0, c0 = 17.3, 22.8
    Lidar(LidarConfig(range_m=6.0, n_rays=360), RES).scan(truth, *xy_of(r0, c0), observed)
    rows, cols = np.mgrid[0:40, 0:40]
    centre_dist = np.hypot(rows + 0.5 - r0, cols + 0.5 - c0)
    range_cells = 12.0
    assert np.all(observed[centre_dist <= range_cells - 1.0] == FREE)
    assert np.all(observed[centre_dist > range_cells + 1.0] == UNKNOWN)


def test_diagonal_wall_is_opaque():
    truth = free_map()
    idx = np.arange(40)
    truth[idx, idx] = OCCUPIED  # 8-connected diagonal wall: cells touch only at corners
    observed = np.zeros_like(truth)
    # from a cell centre at 45 deg to the wall, some rays pass exactly through its corners
    Lidar(LidarConfig(range_m=10.0, n_rays=720), RES).scan(truth, *xy_of(25.5, 15.5), observed)
    rows, cols = np.mgrid[0:40, 0:40]
    assert np.all(observed[rows < cols] == UNKNOWN)
    assert np.any(observed[rows == cols] == OCCUPIED)


def test_ray_through_a_corner_gap_is_stopped():
    truth = free_map(10, 10)
    truth[5, 4] = OCCUPIED
    truth[4, 5] = OCCUPIED  # two occupied cells touching at the corner (5, 5)
    observed = np.zeros_like(truth)
    Lidar(LidarConfig(range_m=4.0, n_rays=8), RES).scan(truth, *xy_of(4.5, 4.5), observed)
    assert observed[5, 5] == UNKNOWN and observed[6, 6] == UNKNOWN
    assert observed[5, 4] == OCCUPIED and observed[4, 5] == OCCUPIED


def test_team_and_robot_maps_and_newly_known_count():
    truth = free_map()
    truth[10:30, 19:21] = OCCUPIED
    lidar = Lidar(LidarConfig(range_m=8.0, n_rays=360), RES)
    team = np.zeros_like(truth)
    robot_a = np.zeros_like(truth)
    robot_b = np.zeros_like(truth)
    n_a = lidar.scan(truth, *xy_of(20.5, 8.5), team, robot_a)
    assert n_a == int((robot_a != UNKNOWN).sum()) == int((team != UNKNOWN).sum())
    before = team.copy()
    n_b = lidar.scan(truth, *xy_of(20.5, 31.5), team, robot_b)
    # B's own map holds exactly what B saw; the team map is the union of both
    expected_b = visible_mask(truth, 20.5, 31.5, lidar.range_cells, 360)
    assert np.array_equal(robot_b != UNKNOWN, expected_b)
    assert np.array_equal(team != UNKNOWN, (robot_a != UNKNOWN) | (robot_b != UNKNOWN))
    assert n_b == int((team != UNKNOWN).sum() - (before != UNKNOWN).sum())
    assert n_b > 0
    # robot A's map did not change with B's scan
    assert not np.any((robot_a != UNKNOWN) & (robot_b != UNKNOWN) & (robot_a != robot_b))
    # scanning again from the same place finds nothing new
    assert lidar.scan(truth, *xy_of(20.5, 31.5), team) == 0


def test_count_within_counts_only_masked_new_cells():
    truth = free_map()
    lidar = Lidar(LidarConfig(range_m=5.0, n_rays=360), RES)
    mask = np.zeros(truth.shape, dtype=bool)
    mask[:, :20] = True
    observed = np.zeros_like(truth)
    n = lidar.scan(truth, *xy_of(20.5, 20.5), observed, count_within=mask)
    assert n == int(((observed != UNKNOWN) & mask).sum())
    assert n < int((observed != UNKNOWN).sum())


def test_visible_mask_matches_a_scan():
    rng = np.random.default_rng(3)
    truth = np.where(rng.random((50, 50)) < 0.08, OCCUPIED, FREE).astype(np.uint8)
    truth[25, 25] = FREE
    observed = np.zeros_like(truth)
    lidar = Lidar(LidarConfig(range_m=7.0, n_rays=360), RES)
    lidar.scan(truth, *xy_of(25.4, 25.7), observed)
    mask = visible_mask(truth, 25.4, 25.7, lidar.range_cells, 360)
    assert np.array_equal(mask, observed != UNKNOWN)
    assert np.array_equal(observed[mask], truth[mask])


def test_count_visible_unknown_hand_built():
    # one row of 11 cells, range 3 cells: cells entered within 3 cells are columns 2..8
    row = np.zeros((1, 11), dtype=np.uint8)
    counts = count_visible_unknown(row, np.array([0.5]), np.array([5.5]), 3.0, 360)
    assert counts.tolist() == [7]  # every cell once, although many rays reach it
    row[0, 7] = OCCUPIED  # opaque, known: stops the ray, not counted
    row[0, 3] = FREE  # known, transparent: not counted, but cells behind it are
    counts = count_visible_unknown(
        row, np.array([0.5, 0.5, 0.5]), np.array([5.5, 1.5, 20.0]), 3.0, 360
    )
    # point 1: cols 2, 4, 5, 6 unknown (3 free, 7 occupied, 8 behind it);
    # point 2: cols 0, 1, 2, 4 (3 free); point 3 lies outside the map
    assert counts.tolist() == [4, 4, 0]


def test_count_visible_unknown_agrees_with_visible_mask():
    rng = np.random.default_rng(5)
    cells = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.uint8), size=(40, 40), p=[0.6, 0.3, 0.1])
    rows = rng.uniform(0, 40, 25)
    cols = rng.uniform(0, 40, 25)
    counts = count_visible_unknown(cells, rows, cols, 9.0, 180)
    for k in range(25):
        mask = visible_mask(cells, rows[k], cols[k], 9.0, 180)
        assert counts[k] == int((mask & (cells == UNKNOWN)).sum())


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="n_rays"):
        LidarConfig(n_rays=0)
    with pytest.raises(ValueError, match="range_m"):
        LidarConfig(range_m=-1.0)
    lidar = Lidar(LidarConfig(), RES)
    truth = free_map()
    with pytest.raises(ValueError, match="outside the map"):
        lidar.scan(truth, -1.0, 5.0, np.zeros_like(truth))
    with pytest.raises(ValueError, match="shape"):
        lidar.scan(truth, 5.0, 5.0, np.zeros((10, 10), dtype=np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        lidar.scan(truth.astype(np.int32), 5.0, 5.0, np.zeros_like(truth))


def _rim_and_open(cells: np.ndarray) -> np.ndarray:
    """Every cell a ray can enter: non-occupied cells and occupied cells 4-adjacent to one."""
    from genexplore.datagen.robots import _enterable

    return _enterable(cells)


@pytest.mark.parametrize("limits", [(0, 0, 0), (2, 8, 32), (64, 64, 64)])
def test_pending_scan_equals_the_full_scan_on_a_partly_known_map(limits):
    from genexplore.datagen.robots import _BLOCK_SHIFT, _block_counts
    from genexplore.robot.lidar import inverse_directions, ray_directions, scan_kernel, scan_pending_kernel

    rng = np.random.default_rng(3)
    truth = free_map(50, 46)
    for _ in range(10):
        r, c = rng.integers(0, 44, size=2)
        truth[r : r + rng.integers(1, 8), c : c + rng.integers(1, 8)] = OCCUPIED
    within = _rim_and_open(truth)
    cos_a, sin_a = ray_directions(180)
    inv_cos, inv_sin = inverse_directions(cos_a, sin_a)
    full = np.zeros_like(truth)
    blocks_full = _block_counts(within, _BLOCK_SHIFT)
    fast = full.copy()
    blocks_fast = blocks_full.copy()
    reach = np.empty(cos_a.size)
    free_r, free_c = np.nonzero(truth == FREE)
    seen_news = 0
    # a walk of scans from random free points, plus exact cell corners and centres
    points = [(free_r[i] + rng.random(), free_c[i] + rng.random())
              for i in rng.choice(free_r.size, 120)]
    points += [(float(free_r[i]), float(free_c[i])) for i in rng.choice(free_r.size, 20)]
    points += [(free_r[i] + 0.5, free_c[i] + 0.5) for i in rng.choice(free_r.size, 20)]
    for row_f, col_f in points:
        a = scan_kernel(truth, row_f, col_f, 7.0, cos_a, sin_a, full, within, True, blocks_full,
                        _BLOCK_SHIFT)
        b = scan_pending_kernel(truth, row_f, col_f, 7.0, cos_a, sin_a, inv_cos, inv_sin, fast,
                                within, blocks_fast, _BLOCK_SHIFT, reach, *limits)
        assert a == b
        assert np.array_equal(full, fast) and np.array_equal(blocks_full, blocks_fast)
        seen_news += a > 0
    assert seen_news > 10 and 0 < (full != UNKNOWN).mean() < 1  # the walk did see news
