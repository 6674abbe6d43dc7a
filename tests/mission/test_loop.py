"""The simulation loop: safety of the motion, logging, persistence, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from genexplore.allocation.rewards import available_rewards
from genexplore.mission import SERIES_COLUMNS, TrialLog, choose_starts, run_trial
from genexplore.mission.world import mission_streams
from genexplore.world.grid import FREE, OccupancyGrid

from .conftest import mission_config as _config


# -- the trial ------------------------------------------------------------------------------
def test_series_has_expected_columns_and_times(log):
    cols = set(log.series.columns)
    assert set(SERIES_COLUMNS) <= cols and {"x_0", "y_2"} <= cols
    t = log.series["time_s"].to_numpy()
    assert t[0] == 0.0
    assert np.allclose(np.diff(t), 2.5)  # one row per prediction period
    assert t[-1] <= 20.0 + 1e-9


def test_coverage_grows_monotonically(log):
    explored = log.series["explored"].to_numpy()
    assert np.all(np.diff(explored) >= 0)
    assert explored[-1] > explored[0]
    # observed-only accuracy is the 50 % guess rule on the same cells
    assert np.allclose(log.series["obs_acc_observable"], 0.5 + 0.5 * explored)


def test_robots_stay_on_the_map_and_in_free_cells(log):
    traj = log.trajectory_m.reshape(-1, 2)
    h, w = log.truth.shape
    col = np.floor(traj[:, 0] / log.resolution_m).astype(int)
    row = np.floor(traj[:, 1] / log.resolution_m).astype(int)
    assert np.all((row >= 0) & (row < h) & (col >= 0) & (col < w))
    assert np.all(log.truth[row, col] == FREE)
    steps = np.linalg.norm(np.diff(log.trajectory_m, axis=0), axis=2)
    assert steps.max() <= log.config.speed_mps * log.config.dt_s + 1e-5
    assert steps.sum() > 0  # they did move


def test_team_map_agrees_with_truth_where_known(log):
    known = log.team_map != 0
    assert known.any()
    assert np.array_equal(log.team_map[known], log.truth[known])


def test_snapshots_and_frames(log):
    assert list(log.snapshots) == ["0.20", "0.35"]
    for snap in log.snapshots.values():
        assert snap["explored"] >= float(list(log.snapshots)[0]) - 1e-9
        assert snap["cells"].shape == log.truth.shape and snap["entropy"].shape == log.truth.shape
        assert np.all(snap["entropy"][snap["cells"] != 0] == 0)  # observed cells carry none
    assert log.frames is not None
    assert log.frames["cells"].shape[0] == len(log.frames["time_s"]) >= 4  # every 5 s over 20 s


def test_save_and_load_equal(log, tmp_path):
    folder = log.save(tmp_path / "trial")
    assert sorted(p.name for p in folder.iterdir()) == ["arrays.npz", "log.json", "series.parquet"]
    back = TrialLog.load(folder)
    assert back.equals(log)
    assert back.config == log.config
    # and a changed log is not equal
    back.series.loc[1, "explored"] += 0.1
    assert not back.equals(log)


def test_same_seed_same_log_other_seed_differs(town, log):
    again = run_trial(town, _config(time_cap_s=20.0, frame_period_s=5.0), np.random.default_rng(3))
    assert again.equals(log)
    other = run_trial(town, _config(time_cap_s=20.0, frame_period_s=5.0), np.random.default_rng(4))
    assert not other.equals(log)


@pytest.mark.parametrize("reward", available_rewards())
def test_each_reward_runs_from_the_same_starts(town, reward):
    cfg = _config(reward=reward, time_cap_s=10.0, snapshot_coverages=(0.9,))
    out = run_trial(town, cfg, np.random.default_rng(3))
    assert out.config.reward == reward
    assert out.series["explored"].iloc[-1] > out.series["explored"].iloc[0]
    ref = choose_starts(town.grid, cfg, mission_streams(np.random.default_rng(3)).starts)
    assert np.allclose(out.meta["starts_m"], ref)


def test_stops_at_full_coverage(town):
    cfg = _config(stop_coverage=0.3, time_cap_s=200.0, snapshot_coverages=(0.2,))
    out = run_trial(town, cfg, np.random.default_rng(3))
    assert out.meta["end_reason"] == "coverage"
    assert out.series["explored"].iloc[-1] >= 0.3
    assert out.duration_s < 200.0


def test_given_predictor_is_used(town):
    calls = []

    class Counting:
        name = "counting"

        def predict(self, observed, *, n_samples, generator):
            calls.append(n_samples)
            return np.full((n_samples,) + observed.shape, 0.25, dtype=np.float32)

    cfg = dataclasses.replace(_config(time_cap_s=5.0), n_samples=2)
    run_trial(town, cfg, np.random.default_rng(0), predictor=Counting())
    assert calls == [2, 2, 2]  # t = 0, 2.5, 5


def test_runs_with_a_tiny_untrained_learned_predictor(town):
    from genexplore.predictors import make_predictor

    model = make_predictor("lama", resolution=32, base_channels=4, n_downsample=2, n_blocks=1)
    cfg = _config(time_cap_s=5.0, n_samples=2, snapshot_coverages=(0.9,))
    a = run_trial(town, cfg, np.random.default_rng(5), predictor=model)
    b = run_trial(town, cfg, np.random.default_rng(5), predictor=model)
    acc = a.series["pred_acc_observable"].to_numpy()
    assert np.all((acc >= 0) & (acc <= 1)) and len(acc) == 3
    assert a.equals(b)  # the torch sampling is seeded from the trial's generator


def _open_mission(shape=(40, 40)):
    """A bare mission on an all-free 20 m map (no trial run), for the path checks."""
    from genexplore.mission import Simulation
    from genexplore.predictors import load_predictor

    truth = OccupancyGrid(np.full(shape, FREE, dtype=np.uint8), 0.5)
    starts = np.array([[2.25, 2.25], [2.25, 4.25], [2.25, 6.25]])
    streams = np.random.default_rng(0).spawn(3)
    return Simulation(truth, _config(), load_predictor("prior"), starts, None, streams)


def test_new_obstacle_near_a_path_forces_a_replan_and_a_far_one_does_not():
    mission = _open_mission()
    robot = mission.robots[0]
    path = np.array([[2.25, 2.25], [17.25, 2.25]])  # along row 4
    # an obstacle three rows above the path: outside its footprint (the 8 neighbours at 0.5 m)
    robot.path, robot.leg, robot.goal_id = path.copy(), 1, 0
    mission.map.new_occupied = [np.array([[7, 20]])]
    mission.check_paths()
    assert robot.path is not None and mission.map.new_occupied == []
    # an obstacle diagonally next to the path's cells: its footprint covers them
    mission.map.new_occupied = [np.array([[5, 20]])]
    mission.check_paths()
    assert robot.path is None
    # the robot's own cell never blocks it, so a robot can drive out of a fresh footprint
    robot.path, robot.leg, robot.goal_id = path.copy(), 1, 0
    mission.map.new_occupied = [np.array([[3, 3]])]  # on row 4 it covers cols 2-4: only the start cell
    mission.check_paths()
    assert robot.path is not None


def test_motion_refuses_segments_into_occupied_or_off_the_map():
    mission = _open_mission()
    mission.world.occupied[4, 10] = True
    assert mission._free_segment(np.array([2.25, 2.25]), np.array([4.75, 2.25]))
    assert not mission._free_segment(np.array([2.25, 2.25]), np.array([5.25, 2.25]))  # enters col 10
    assert not mission._free_segment(np.array([0.25, 0.25]), np.array([-0.25, 0.25]))

