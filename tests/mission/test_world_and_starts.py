"""Maps beyond the generated towns: cells outside the world, starts in the largest free region,
given starts, and a town's trial unchanged by all of it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.mission import choose_starts, run_trial
from genexplore.mission.trial import check_starts, simulation_grid
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from genexplore.world.starts import region_start_cells
from genexplore.world.town import town_from_seed

from .conftest import TINY, Exploding, mission_config

DATA = Path(__file__).parent / "data"


def walled_plan(res: float = 0.5, origin=(0.0, 0.0)) -> OccupancyGrid:
    """Two rooms and a corridor, walled all round (no free edge cell), plus a closet."""
    cells = np.full((24, 40), OCCUPIED, dtype=np.uint8)
    cells[2:10, 2:18] = FREE  # room A
    cells[2:10, 22:38] = FREE  # room B
    cells[10:14, 2:38] = FREE  # corridor
    cells[17:22, 30:34] = FREE  # closet, not connected
    return OccupancyGrid(cells, res, origin)


def test_town_trial_is_bit_identical_to_a_saved_run():
    """A map without unknown cells runs exactly as before unknown cells meant 'outside'
    (the saved run was made by the code before that change, same town, seed and config)."""
    saved = np.load(DATA / "town_1_0_seed3_5s.npz")
    # the task life cycle and goal hysteresis came later and change the allocation: off here
    cfg = mission_config(time_cap_s=5.0, retire_tasks=False, goal_margin=0.0)
    log = run_trial(town_from_seed((1, 0), TINY), cfg, np.random.default_rng(3))
    for col in log.series.columns:
        if col == "stalled":  # a column the saved run's code did not log: none of its 5 s stalled
            assert not log.series[col].any()
            continue
        np.testing.assert_array_equal(log.series[col].to_numpy().astype(np.float64), saved[f"series/{col}"],
                                      err_msg=col)
    for name in ("trajectory_m", "truth", "team_map", "entropy"):
        np.testing.assert_array_equal(getattr(log, name), saved[name], err_msg=name)
    assert "n_outside" not in log.meta


def test_walled_plan_starts_in_the_largest_free_region():
    grid = walled_plan()
    with pytest.raises(InputError, match="no free cell on its edge"):
        choose_starts(grid, mission_config(), np.random.default_rng(0))
    cfg = mission_config(start="region", n_robots=3, robot_radius_m=0.25)
    starts = choose_starts(grid, cfg, np.random.default_rng(0))
    assert starts.shape == (3, 2)
    rows, cols = grid.world_to_cell(starts[:, 0], starts[:, 1])
    assert (grid.cells[rows, cols] == FREE).all()
    assert (rows < 14).all()  # never in the closet
    d = np.hypot(*(starts[:, None] - starts[None]).transpose(2, 0, 1))
    assert d[np.triu_indices(3, 1)].min() >= cfg.start_spacing_m - 1e-9
    again = choose_starts(grid, cfg, np.random.default_rng(0))
    np.testing.assert_array_equal(starts, again)
    other = [choose_starts(grid, cfg, np.random.default_rng(s))[0] for s in range(1, 6)]
    assert any(not np.array_equal(o, starts[0]) for o in other)


def test_region_start_cells_refuses_a_map_without_room():
    cells = np.full((6, 6), OCCUPIED, dtype=np.uint8)
    cells[2, 2] = FREE
    with pytest.raises(InputError, match="no free cell with room"):
        region_start_cells(OccupancyGrid(cells, 0.5), 3, 0.5)


def test_unknown_cells_are_outside_the_world():
    """A ROS-style map: a walled plan inside a band of unknown cells.  The unknown cells are
    walls to the simulation, never counted, and never a start."""
    plan = walled_plan()
    cells = np.full((30, 46), UNKNOWN, dtype=np.uint8)
    cells[3:27, 3:43] = plan.cells
    cells[3:27, 3:5] = UNKNOWN  # a mapped wall missing: the corridor opens onto unknown
    cells[5:17, 5] = OCCUPIED
    grid = OccupancyGrid(cells, 0.5, (-10.0, 5.0))
    sim = simulation_grid(grid)
    assert (sim.cells[cells == UNKNOWN] == OCCUPIED).all()
    assert (sim.cells[cells != UNKNOWN] == cells[cells != UNKNOWN]).all()
    cfg = mission_config(start="region", robot_radius_m=0.25, time_cap_s=10.0)
    log = run_trial(grid, cfg, np.random.default_rng(1))
    assert log.meta["n_outside"] == int((cells == UNKNOWN).sum())
    from genexplore.world.grid import observable_mask

    assert log.meta["n_observable"] == int(observable_mask(grid).sum())
    assert not (observable_mask(grid) & (cells == UNKNOWN)).any()
    # no robot ever stood in an outside cell
    traj = log.trajectory_m.reshape(-1, 2)
    rows, cols = grid.world_to_cell(traj[:, 0], traj[:, 1])
    assert (cells[rows, cols] == FREE).all()
    # what the team saw of the outside is wall; the all-cells accuracy counts only inside cells
    seen_outside = (cells == UNKNOWN) & (log.team_map != UNKNOWN)
    assert (log.team_map[seen_outside] == OCCUPIED).all()


def test_all_cells_metrics_count_only_cells_inside_the_world():
    from genexplore.mission import Simulation
    from genexplore.predictors import load_predictor
    from genexplore.world.metrics import observed_only_accuracy

    cells = np.full((20, 30), UNKNOWN, dtype=np.uint8)
    cells[5:15, 5:25] = OCCUPIED
    cells[6:14, 6:24] = FREE
    grid = OccupancyGrid(cells, 0.5)
    cfg = mission_config(n_robots=1)
    starts = grid.cell_to_world(np.array([10]), np.array([15]))
    sim = Simulation(grid, cfg, load_predictor("prior"), np.column_stack(starts), None,
                     list(np.random.default_rng(0).spawn(3)))
    sim.sense()
    m = sim.metrics()
    inside = cells != UNKNOWN
    assert m["known_all"] == pytest.approx(((sim.map.cells != UNKNOWN) & inside).sum() / inside.sum())
    assert m["obs_acc_all"] == pytest.approx(observed_only_accuracy(sim.map.cells, sim.world.cells, inside))
    # the room is seen (nearly) whole; the outside is not counted, so the share over all cells is lower
    assert m["explored"] > 0.95
    assert m["known_all"] > ((sim.map.cells != UNKNOWN).sum() / cells.size) + 0.2


def test_given_starts_are_used_and_checked():
    grid = walled_plan(res=0.1, origin=(1000.0, -500.0))  # 4 m x 2.4 m, far from 0
    free_xy = grid.cell_to_world(np.array([12]), np.array([5]))
    ok = check_starts(grid, [[float(free_xy[0][0]), float(free_xy[1][0])]], 1)
    assert ok.shape == (1, 2)
    for xy, msg in (((1000.05, -499.95), "inside an obstacle"), ((999.0, -499.0), "outside the map"),
                    ((1000.5, -400.0), "outside the map")):
        with pytest.raises(InputError, match=msg):
            check_starts(grid, [xy], 1)
    with pytest.raises(InputError, match="2 start"):
        check_starts(grid, [[1000.55, -498.75]] * 2, 1)
    with pytest.raises(InputError, match="inside an obstacle"):
        run_trial(grid, mission_config(n_robots=1), np.random.default_rng(0), predictor=Exploding(),
                  starts_m=[(1000.05, -499.95)])


def test_scale_to_resolution_rescales_only_what_counts_cells():
    from genexplore.mission.trial import scale_to_resolution

    cfg = mission_config()
    assert scale_to_resolution(cfg, 0.5) is cfg
    fine = scale_to_resolution(cfg, 0.1)
    # a length: 4 m of frontier at 0.5 m, but never more than the robot's width on a finer map,
    # so a door the robot passes (here 1 m wide: 10 cells at 0.1 m) gets a frontier task
    assert cfg.tasks.min_frontier_cells * 5 > 10
    assert fine.tasks.min_frontier_cells == round(2 * cfg.robot_radius_m / 0.1) == 10
    assert fine.tasks.min_uncertainty_cells == cfg.tasks.min_uncertainty_cells * 25
    assert fine.lidar.n_rays >= 2 * np.pi * cfg.lidar.range_m / 0.1
    assert fine.lidar.range_m == cfg.lidar.range_m and fine.robot_radius_m == cfg.robot_radius_m
    assert fine.tasks.min_task_spacing_m == cfg.tasks.min_task_spacing_m
    coarse = scale_to_resolution(cfg, 1.0)
    assert coarse.lidar.n_rays == cfg.lidar.n_rays and coarse.tasks.min_frontier_cells == 4


def _plan_in_metres(res: float) -> OccupancyGrid:
    """A 40 m x 25 m floor (0.5 m walls, 1.5 m doors) rasterised at ``res``."""
    n = lambda m: int(round(m / res))  # noqa: E731
    c = np.full((n(25), n(40)), FREE, np.uint8)
    t = n(0.5)
    c[:t], c[-t:], c[:, :t], c[:, -t:] = OCCUPIED, OCCUPIED, OCCUPIED, OCCUPIED
    c[n(8):n(8.5), :] = OCCUPIED
    for x in (10, 20, 30):
        c[n(8):, n(x):n(x + 0.5)] = OCCUPIED
    for d in (4, 14, 24, 34):
        c[n(8):n(8.5), n(d):n(d + 1.5)] = FREE
    c[n(16):n(16.5), n(20):] = OCCUPIED
    for d in (24, 34):
        c[n(16):n(16.5), n(d):n(d + 1.5)] = FREE
    return OccupancyGrid(c, res)


@pytest.mark.slow
def test_a_fine_map_explores_like_a_coarse_map_of_the_same_metres():
    """The same floor at 0.1 m and 0.5 m, the same starts in metres: 90 % explored at about
    the same time (measured: 42.5 s at 0.5 m, 52.5 s at 0.1 m, prior predictor, 3 robots)."""
    from genexplore.mission import MissionConfig
    from genexplore.mission.trial import scale_to_resolution
    from genexplore.predictors import load_predictor
    from genexplore.predictors.resampled import ResampledPredictor

    times = {}
    for res in (0.5, 0.1):
        cfg = scale_to_resolution(MissionConfig(predictor="prior", time_cap_s=90.0, snapshot_coverages=(0.5,)), res)
        log = run_trial(_plan_in_metres(res), cfg, np.random.default_rng(0),
                        predictor=ResampledPredictor(load_predictor("prior"), res),
                        starts_m=[(5.25, 4.25), (7.25, 4.25), (5.25, 2.25)])
        times[res] = log.time_to_reach("explored", 0.9)
    assert np.isfinite(times[0.5]) and np.isfinite(times[0.1])
    assert abs(times[0.1] - times[0.5]) <= 0.35 * times[0.5]


def test_a_start_closer_to_a_wall_than_the_robot_radius_is_refused(tmp_path, capsys):
    cells = np.full((100, 100), FREE, dtype=np.uint8)  # a walled 10 m room at 0.1 m
    cells[:3, :] = cells[-3:, :] = cells[:, :3] = cells[:, -3:] = OCCUPIED
    room = OccupancyGrid(cells, 0.1)
    # the wall ends at x = 0.3 m: a start at x = 0.65 m (a cell centre) is 0.35 m from it
    with pytest.raises(InputError, match=r"start \(0.65, 5\) is 0.35 m from the nearest obstacle, less than "
                                         r"the robot radius 0.5 m"):
        check_starts(room, [[0.65, 5.0]], 1, robot_radius_m=0.5)
    assert check_starts(room, [[0.65, 5.0]], 1, robot_radius_m=0.3).shape == (1, 2)
    assert check_starts(room, [[0.65, 5.0]], 1).shape == (1, 2)  # no radius given: not checked
    from genexplore.world.mapio import save_map
    from tests.helpers.cli import one_line_error, run_cli

    path = save_map(tmp_path / "room.yaml", room)
    code, _, err = run_cli(capsys, "explore", "--map", path, "--robots", 1, "--start", "0.65,5",
                           "--out", tmp_path / "out")
    line = one_line_error(err)
    assert code != 0 and "--start: start (0.65, 5) is 0.35 m" in line and "(--robot-radius-m)" in line
    assert not (tmp_path / "out").exists()
