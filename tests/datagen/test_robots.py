"""Data-generation robots: collision-free driving, coverage snapshots, determinism, bad maps."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from genexplore.datagen.robots import (
    TRAIN_LEVELS,
    BounceConfig,
    run_rollout,
    start_cells,
)
from genexplore.robot.lidar import Lidar, LidarConfig
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, coverage, observable_mask

RES = 0.5
SHORT_LIDAR = LidarConfig(range_m=4.0, n_rays=180)


def block_map() -> OccupancyGrid:
    """40 x 40 cells (20 m) with a few blocks, a thin wall and a diagonal wall."""
    cells = np.full((40, 40), FREE, dtype=np.uint8)
    cells[8:16, 6:14] = OCCUPIED
    cells[24:34, 22:30] = OCCUPIED
    cells[5:20, 27] = OCCUPIED
    idx = np.arange(8)
    cells[28 + idx, 4 + idx] = OCCUPIED
    return OccupancyGrid(cells, RES)


def random_map(rng: np.random.Generator) -> OccupancyGrid:
    cells = np.full((48, 48), FREE, dtype=np.uint8)
    for _ in range(int(rng.integers(3, 9))):
        r, c = rng.integers(0, 44, size=2)
        h, w = rng.integers(2, 12, size=2)
        cells[r : r + h, c : c + w] = OCCUPIED
    cells[0, :] = FREE  # keep a free edge so robots can start
    return OccupancyGrid(cells, RES)


def cells_of(grid: OccupancyGrid, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return grid.world_to_cell(xy[..., 0], xy[..., 1])


def assert_collision_free(grid: OccupancyGrid, rollout, config: BounceConfig) -> None:
    paths = rollout.paths_m.astype(np.float64)
    rows, cols = cells_of(grid, paths)
    assert np.all(grid.in_bounds(rows, cols)), "a robot left the map"
    assert np.all(grid.cells[rows, cols] != OCCUPIED), "a robot stood in an occupied cell"
    dist = distance_transform_edt(grid.cells != OCCUPIED)
    clearance = config.robot_radius_m / RES + 0.5
    assert np.all(dist[rows, cols] >= clearance), "a robot came closer to a wall than its radius"
    # the straight segments between recorded positions cross no occupied cell
    t = np.linspace(0.0, 1.0, 41)[None, None, :, None]
    seg = paths[:, :-1, None, :] * (1 - t) + paths[:, 1:, None, :] * t
    seg_rows, seg_cols = cells_of(grid, seg)
    assert np.all(grid.cells[seg_rows, seg_cols] != OCCUPIED), "a move crossed an obstacle"


def test_driving_is_collision_free_over_many_seeds():
    config = BounceConfig(max_time_s=40.0, stop_coverage=1.0, stop_at_last_level=False)
    grid = block_map()
    observable = observable_mask(grid)
    for seed in range(20):
        rollout = run_rollout(grid, (), np.random.default_rng(seed), config=config, lidar=SHORT_LIDAR,
                              observable=observable)
        n_robots, n_positions, two = rollout.paths_m.shape
        assert (n_robots, two) == (3, 2) and n_positions <= config.max_steps + 1
        assert n_positions == config.max_steps + 1 or rollout.final_coverage == 1.0
        assert_collision_free(grid, rollout, config)
        # robots actually move, and not only along one line
        assert np.ptp(rollout.paths_m[..., 0]) > 2.0 and np.ptp(rollout.paths_m[..., 1]) > 2.0


def test_driving_is_collision_free_on_random_maps():
    config = BounceConfig(n_robots=2, max_time_s=30.0, robot_radius_m=0.25, stop_coverage=1.0, stop_at_last_level=False)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        grid = random_map(rng)
        rollout = run_rollout(grid, (), rng, config=config, lidar=SHORT_LIDAR)
        assert_collision_free(grid, rollout, config)


def test_robots_start_on_free_edge_cells():
    grid = block_map()
    rollout = run_rollout(grid, (0.3,), np.random.default_rng(1), lidar=SHORT_LIDAR)
    rows, cols = cells_of(grid, rollout.paths_m[:, 0].astype(np.float64))
    on_edge = (rows == 0) | (rows == 39) | (cols == 0) | (cols == 39)
    assert np.all(on_edge)
    assert len({(int(r), int(c)) for r, c in zip(rows, cols)}) == 3
    candidates = {tuple(rc) for rc in start_cells(grid).tolist()}
    assert all((int(r), int(c)) in candidates for r, c in zip(rows, cols))


def test_snapshots_at_the_levels_with_monotone_coverage():
    grid = block_map()
    observable = observable_mask(grid)
    config = BounceConfig()
    rollout = run_rollout(
        grid, TRAIN_LEVELS, np.random.default_rng(7), config=config, lidar=SHORT_LIDAR, frame_every=1
    )
    snaps = rollout.snapshots
    assert [s.level for s in snaps] == list(TRAIN_LEVELS)
    previous_known = np.zeros(grid.shape, dtype=bool)
    for snap in snaps:
        assert snap.cells.dtype == np.uint8 and snap.cells.shape == grid.shape
        assert snap.coverage == pytest.approx(coverage(snap.cells, observable))
        assert snap.coverage >= snap.level
        assert snap.time_s == pytest.approx(snap.step * config.dt_s)
        known = snap.cells != UNKNOWN
        assert np.all(known >= previous_known)  # knowledge only grows
        previous_known = known
        # the snapshot is taken at the first step whose coverage reaches the level
        assert np.array_equal(rollout.frames[snap.step], snap.cells)
        if snap.step > 0:
            assert coverage(rollout.frames[snap.step - 1], observable) < snap.level
        known_cells = snap.cells[known]
        assert np.array_equal(known_cells, grid.cells[known])
    steps = [s.step for s in snaps]
    assert steps == sorted(steps)
    # default stop_at_last_level: the rollout ends at the step that reached the last level
    assert rollout.time_s == pytest.approx(snaps[-1].time_s)
    assert rollout.final_coverage == pytest.approx(snaps[-1].coverage)


def test_one_step_past_two_levels_gives_the_same_map_twice():
    grid = block_map()
    rollout = run_rollout(grid, (0.5, 0.5001), np.random.default_rng(2), lidar=SHORT_LIDAR)
    a, b = rollout.snapshots
    assert a.step == b.step and a.coverage == b.coverage
    assert np.array_equal(a.cells, b.cells)
    assert (a.level, b.level) == (0.5, 0.5001)


def test_team_map_is_the_union_of_scans_from_every_position():
    grid = block_map()
    config = BounceConfig(max_time_s=30.0, stop_coverage=1.0, stop_at_last_level=False)
    rollout = run_rollout(grid, (), np.random.default_rng(4), config=config, lidar=SHORT_LIDAR, frame_every=1)
    expected = np.zeros(grid.shape, dtype=np.uint8)
    lidar = Lidar(SHORT_LIDAR, RES)
    for x, y in rollout.paths_m.reshape(-1, 2).astype(np.float64):
        lidar.scan(grid.cells, x, y, expected)
    assert np.array_equal(rollout.frames[-1], expected)
    assert rollout.final_coverage == pytest.approx(coverage(expected, observable_mask(grid)))


def test_explores_a_small_map_to_the_stop_coverage():
    grid = block_map()
    config = BounceConfig(stop_coverage=0.99, stop_at_last_level=False)
    rollout = run_rollout(grid, (0.2, 0.8), np.random.default_rng(0), config=config)
    assert rollout.final_coverage >= 0.99
    assert rollout.paths_m.shape[1] == round(rollout.time_s / config.dt_s) + 1
    assert len(rollout.snapshots) == 2


def test_frames_every_n_steps():
    grid = block_map()
    config = BounceConfig(max_time_s=10.0, stop_coverage=1.0, stop_at_last_level=False)
    rollout = run_rollout(grid, (), np.random.default_rng(0), config=config, lidar=SHORT_LIDAR, frame_every=7)
    assert len(rollout.frames) == config.max_steps // 7 + 1
    assert run_rollout(grid, (), np.random.default_rng(0), config=config, lidar=SHORT_LIDAR).frames == ()


def test_same_seed_same_rollout_other_seed_other_rollout():
    grid = block_map()
    a = run_rollout(grid, TRAIN_LEVELS, np.random.default_rng(11), lidar=SHORT_LIDAR)
    b = run_rollout(grid, TRAIN_LEVELS, np.random.default_rng(11), lidar=SHORT_LIDAR)
    c = run_rollout(grid, TRAIN_LEVELS, np.random.default_rng(12), lidar=SHORT_LIDAR)
    assert np.array_equal(a.paths_m, b.paths_m)
    assert all(np.array_equal(s.cells, t.cells) for s, t in zip(a.snapshots, b.snapshots))
    assert a.time_s == b.time_s
    assert not np.array_equal(a.paths_m[:, :2], c.paths_m[:, :2])


def test_bad_maps_and_options_raise():
    walled = np.full((20, 20), FREE, dtype=np.uint8)
    walled[0, :] = walled[-1, :] = walled[:, 0] = walled[:, -1] = OCCUPIED
    with pytest.raises(ValueError, match="no free cell on its edge"):
        run_rollout(OccupancyGrid(walled, RES), TRAIN_LEVELS, np.random.default_rng(0))
    narrow = np.full((20, 20), OCCUPIED, dtype=np.uint8)
    narrow[0, 5] = narrow[0, 12] = FREE  # free edge cells, but no room for a robot
    with pytest.raises(ValueError, match="fewer than n_robots"):
        start_cells(OccupancyGrid(narrow, RES))
    grid = block_map()
    with pytest.raises(ValueError, match="levels"):
        run_rollout(grid, (0.0, 0.5), np.random.default_rng(0))
    with pytest.raises(ValueError, match="levels"):
        run_rollout(grid, (0.5, 0.5), np.random.default_rng(0))
    with pytest.raises(ValueError, match="frame_every"):
        run_rollout(grid, (0.5,), np.random.default_rng(0), frame_every=0)
    with pytest.raises(ValueError, match="n_robots"):
        BounceConfig(n_robots=0)
    with pytest.raises(ValueError, match="speed_mps"):
        BounceConfig(speed_mps=0.0)
    with pytest.raises(ValueError, match="stop_coverage"):
        BounceConfig(stop_coverage=1.5)


@pytest.mark.parametrize("shape", [(1, 1), (1, 30), (30, 1)])
def test_map_too_small_for_the_potential_field_refused(shape):
    # it once ended in numpy's "Shape of array too small to calculate a numerical gradient"
    truth = OccupancyGrid(np.full(shape, FREE, dtype=np.uint8), RES)
    with pytest.raises(ValueError, match=f"map of {shape[0]} x {shape[1]} cells is too small for "
                                         "a rollout.*at least 2 cells along each side") as info:
        run_rollout(truth, (0.5,), np.random.default_rng(0), config=BounceConfig(n_robots=1))
    assert "\n" not in str(info.value)


def test_smallest_map_runs():
    truth = OccupancyGrid(np.full((2, 2), FREE, dtype=np.uint8), RES)
    rollout = run_rollout(truth, (0.5,), np.random.default_rng(0), config=BounceConfig(n_robots=1))
    assert rollout.final_coverage == 1.0 and len(rollout.snapshots) == 1


@pytest.mark.parametrize("kwargs,match", [
    ({"n_robots": np.int64(2)}, None),  # numpy integers pass, like every config
    ({"n_robots": True}, "n_robots must be an integer"),
    ({"n_robots": 2.0}, "n_robots must be an integer"),
    ({"stuck_window_steps": np.int32(4)}, None),
    ({"stuck_window_steps": 4.0}, "stuck_window_steps must be an integer"),
    ({"speed_mps": 1e9}, r"speed_mps must be in \[0, 100\]"),
    ({"speed_mps": float("nan")}, "speed_mps must be a finite number"),
    ({"dt_s": 1e6}, r"dt_s must be in \[0, 60\]"),
    ({"max_time_s": float("inf")}, "max_time_s must be a finite number"),
    ({"repulsion_gain": "2"}, "repulsion_gain must be a number"),
    ({"stop_at_last_level": 1}, "stop_at_last_level must be true or false"),
])
def test_bounce_config_validation(kwargs, match):
    if match is None:
        BounceConfig(**kwargs)
        return
    with pytest.raises(ValueError, match=match):
        BounceConfig(**kwargs)


def test_rollout_with_ray_skipping_equals_the_full_scans(monkeypatch):
    """The data engine's scans skip rays that cannot see anything new (scan_pending_kernel);
    with every ray cast (a scan mask that cannot be shortened) the rollout is the same."""
    from genexplore.datagen import robots

    grid = block_map()
    fast = run_rollout(grid, TRAIN_LEVELS, np.random.default_rng(5), lidar=SHORT_LIDAR)
    assert robots.map_field(grid).pending_only
    monkeypatch.setattr(robots, "_enterable", lambda cells: np.ones(cells.shape, dtype=bool))
    assert not robots.map_field(grid).pending_only
    full = run_rollout(grid, TRAIN_LEVELS, np.random.default_rng(5), lidar=SHORT_LIDAR)
    assert np.array_equal(fast.paths_m, full.paths_m)
    assert [s.step for s in fast.snapshots] == [s.step for s in full.snapshots]
    assert len(fast.snapshots) == len(TRAIN_LEVELS)
    for a, b in zip(fast.snapshots, full.snapshots):
        assert a.coverage == b.coverage and np.array_equal(a.cells, b.cells)


def test_a_given_field_is_the_default_one():
    from genexplore.datagen.robots import map_field

    grid = block_map()
    field = map_field(grid)
    a = run_rollout(grid, (0.3, 0.6), np.random.default_rng(2), lidar=SHORT_LIDAR, field=field)
    b = run_rollout(grid, (0.3, 0.6), np.random.default_rng(2), lidar=SHORT_LIDAR)
    assert np.array_equal(a.paths_m, b.paths_m)
    with pytest.raises(ValueError, match="field must be the MapField"):
        run_rollout(OccupancyGrid(np.full((30, 30), FREE, np.uint8), RES), (0.3,),
                    np.random.default_rng(2), field=field)


# -- the waypoint walk for buildings --------------------------------------------------------------
def test_waypoint_walk_goes_through_doors_and_never_sees_a_wrong_cell():
    from genexplore.datagen.robots import map_field, run_waypoint_rollout
    from genexplore.world.floorplan import FloorPlanConfig, floorplan_from_seed
    from genexplore.world.grid import observable_mask

    plan = floorplan_from_seed(4, FloorPlanConfig(width_m=(30.0, 30.0), height_m=(16.0, 16.0)))
    grid = plan.grid
    bounce = BounceConfig(robot_radius_m=0.3, max_time_s=600.0)
    lidar = LidarConfig(range_m=4.0, n_rays=180)
    observable = observable_mask(grid)
    field = map_field(grid, bounce, observable, starts="inside")
    levels = (0.2, 0.5, 0.9)
    a = run_waypoint_rollout(grid, levels, np.random.default_rng(1), config=bounce, field=field,
                             observable=observable, lidar=lidar)
    b = run_waypoint_rollout(grid, levels, np.random.default_rng(1), config=bounce, field=field,
                             observable=observable, lidar=lidar)
    assert [s.level for s in a.snapshots] == list(levels)  # a bounce walk stays in its first room
    assert a.snapshots[0].step < a.snapshots[-1].step
    assert [s.step for s in a.snapshots] == [s.step for s in b.snapshots]
    last = a.snapshots[-1].cells
    known = last != UNKNOWN
    np.testing.assert_array_equal(last[known], grid.cells[known])
    # the robots stand only on cells with room for them, and move at most one step's length
    rows = (a.paths_m[..., 1] / grid.resolution_m).astype(int)
    cols = (a.paths_m[..., 0] / grid.resolution_m).astype(int)
    ok = np.zeros(grid.shape, dtype=bool)
    ok[field.start_cells[:, 0], field.start_cells[:, 1]] = True
    assert ok[rows, cols].all()
    step_m = np.hypot(*np.diff(a.paths_m, axis=1).transpose(2, 0, 1))
    assert step_m.max() <= bounce.speed_mps * bounce.dt_s + 1e-4
    from genexplore.core.errors import InputError

    with pytest.raises(InputError, match="starts must be"):
        map_field(grid, bounce, observable, starts="centre")
