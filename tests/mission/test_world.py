"""The mission's world and its one motion rule, as the mission and the env both use it: a robot
never enters an occupied cell, and it re-plans when a wall appears on its path."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.mission import world as world_mod
from genexplore.mission.plugins import make_planner
from genexplore.mission.world import STREAMS, Motion, Scene, World, mission_streams
from genexplore.robot.lidar import LidarConfig
from genexplore.robot.planner import segment_hits
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

from .conftest import mission_config

START = (0.25, 6.25)  # cell (12, 0): the one edge cell with room for a robot
GOAL = np.array([15.25, 6.25])  # cell (12, 30), behind the wall


def walled_room() -> OccupancyGrid:
    """24 x 40 cells of 0.5 m walled round, a door at the west edge (rows 11-13) and a wall across
    column 20 with a gap at rows 18-21: the straight line from the door to the goal hits the wall."""
    cells = np.full((24, 40), FREE, dtype=np.uint8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCCUPIED
    cells[11:14, 0] = FREE
    cells[1:18, 20] = OCCUPIED
    cells[22, 20] = OCCUPIED
    return OccupancyGrid(cells, 0.5)


def _config(**kw):
    # a 2 m lidar: the wall is seen only when the robot is near it, after it planned straight
    return mission_config(n_robots=1, lidar=LidarConfig(range_m=2.0, n_rays=180), **kw)


def _assert_stays_out_of_obstacles(grid: OccupancyGrid, trail: np.ndarray) -> None:
    rows, cols = grid.world_to_cell(trail[:, 0], trail[:, 1])
    assert np.all(grid.cells[rows.astype(int), cols.astype(int)] == FREE)
    occupied = grid.cells == OCCUPIED
    for p, q in zip(trail[:-1], trail[1:]):
        assert not segment_hits(occupied, p[0], p[1], q[0], q[1], *grid.origin_m, grid.resolution_m, -1, -1, True)


def test_stream_layout_is_one_place():
    streams = mission_streams(np.random.default_rng(7))
    assert streams._fields == STREAMS == ("starts", "tasks", "network", "predictor")
    again = np.random.default_rng(7).spawn(4)
    for mine, ref in zip(streams, again):
        assert mine.bit_generator.seed_seq.spawn_key == ref.bit_generator.seed_seq.spawn_key
        assert mine.integers(1 << 30) == ref.integers(1 << 30)
    assert streams.simulation == (streams.tasks, streams.network, streams.predictor)


def test_world_walls_the_outside_once():
    cells = np.full((6, 8), UNKNOWN, dtype=np.uint8)
    cells[1:5, 1:7] = FREE
    truth = OccupancyGrid(cells, 0.5)
    world = World(truth)
    assert world.truth is truth and np.all(world.cells[cells == UNKNOWN] == OCCUPIED)
    assert np.array_equal(world.inside, cells != UNKNOWN) and not world.observable[0, 0]
    plain = World(walled_room())
    assert plain.inside is None and plain.grid is plain.truth


def test_a_move_into_an_unseen_wall_is_refused_and_the_goal_kept():
    """The planner does not know the wall (nothing was sensed), so it plans straight through it;
    the motion rule stops the robot in front of it, again and again, and keeps its goal."""
    grid = walled_room()
    cfg = _config()
    world = World(grid)
    scene = Scene(world, cfg, np.array([START]), make_planner(None, cfg, world))
    robot = scene.robots[0]
    robot.queue = [5]
    trail = [robot.xy.copy()]
    for _ in range(40):
        scene.move({5: GOAL})
        trail.append(robot.xy.copy())
    trail = np.array(trail)
    _assert_stays_out_of_obstacles(grid, trail)
    assert 9.0 < trail[-1, 0] < 10.0  # in front of the wall at x = 10 m, as close as a step gets it
    assert robot.queue == [5] and robot.path is None  # refused: no path, the goal kept
    assert scene.motion.free_segment((9.9, 6.25), (9.95, 6.25))
    assert not scene.motion.free_segment((9.9, 6.25), (10.1, 6.25))
    assert not scene.motion.free_segment((0.25, 6.25), (-0.25, 6.25))  # off the map


def _drive_mission(grid):
    from genexplore.mission.loop import Simulation
    from genexplore.predictors import load_predictor

    sim = Simulation(grid, _config(), load_predictor("prior"), np.array([START]), None,
                     mission_streams(np.random.default_rng(0)).simulation)
    robot = sim.robots[0]
    robot.queue, sim.tasks_by_id = [0], {0: GOAL}
    sim.sense()
    trail = [robot.xy.copy()]
    for _ in range(200):
        sim.move()
        sim.sense()
        sim.check_paths()
        trail.append(robot.xy.copy())
        if not robot.queue:
            break
    return np.array(trail)


def _drive_env(grid):
    pytest.importorskip("pettingzoo")
    from genexplore.interfaces.env import ExploreParallelEnv

    env = ExploreParallelEnv(grid, n_robots=1, predict=False, crop_cells=64, max_steps=80,
                             lidar=LidarConfig(range_m=2.0, n_rays=180))
    env.reset(seed=0)
    assert np.array_equal(env.positions()[0], START)
    trail = [env.positions()[0].copy()]
    sense = env.sim.sense

    def recording_sense():  # called after every motion step
        trail.append(env.positions()[0].copy())
        return sense()

    env.sim.sense = recording_sense
    reach_m = env.config.mission.tasks.reach_radius_m
    while env.agents and np.hypot(*(env.positions()[0] - GOAL)) > reach_m:
        env.step({"robot_0": env.action_toward("robot_0", GOAL)})
    return np.array(trail)


@pytest.mark.parametrize("drive", [_drive_mission, _drive_env], ids=["mission", "env"])
def test_a_wall_seen_on_the_path_forces_a_replan_around_it(drive, monkeypatch):
    cuts, moves = [], []
    check, move = Motion.check_paths, Motion.move

    def recording_check(self, robots):
        out = check(self, robots)
        cuts.extend(out)
        return out

    def recording_move(self, robot, goals):
        moves.append(robot.index)
        return move(self, robot, goals)

    monkeypatch.setattr(world_mod.Motion, "check_paths", recording_check)
    monkeypatch.setattr(world_mod.Motion, "move", recording_move)
    grid = walled_room()
    trail = drive(grid)
    assert moves and cuts  # both drive through the one rule, and the wall cut the straight path
    _assert_stays_out_of_obstacles(grid, trail)
    assert trail[:, 1].max() > 9.0  # it went round, through the gap at y = 9..11 m
    assert np.hypot(*(trail[-1] - GOAL)) <= _config().tasks.reach_radius_m + 1e-9  # and reached the goal
