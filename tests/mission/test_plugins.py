"""The allocator and planner plug-ins: injected into a trial, registered by name, the defaults
unchanged, and what an allocator is shown (enough for a nearest-frontier baseline)."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.core.registry import Registry
from genexplore.mission import plugins, run_trial
from genexplore.mission.plugins import (
    ALLOCATORS,
    PLANNERS,
    ACBBAAllocator,
    AllocationRequest,
    Allocator,
    Assignment,
    Planner,
    register_allocator,
)
from genexplore.robot.planner import GridPlanner, inflation_offsets
from genexplore.world.grid import FREE, OccupancyGrid

from .conftest import mission_config


class FirstTask:
    """Every robot to the pool's first task; records what it was shown."""

    def __init__(self):
        self.requests: list[AllocationRequest] = []

    def allocate(self, request: AllocationRequest) -> Assignment:
        self.requests.append(request)
        first = [int(request.task_ids[0])] if len(request.task_ids) else []
        return Assignment({i: list(first) for i in range(len(request.positions_m))})


class NearestFrontier:
    """The baseline the protocol is written for: each robot to the task in its nearest frontier
    cluster (by the mission's travel times), from nothing but the request."""

    def allocate(self, request: AllocationRequest) -> Assignment:
        from genexplore.allocation.clusters import frontier_clusters

        grid = request.team_map
        clusters = frontier_clusters(grid.cells, 4)
        if not clusters or not len(request.task_ids):
            return Assignment()
        x, y = grid.cell_to_world(np.array([c[1] for c in clusters]), np.array([c[2] for c in clusters]))
        sites = np.column_stack([x, y])
        queues = {}
        for i, xy in enumerate(request.positions_m):
            site = sites[int(np.argmin(request.travel_time(i, xy, sites)))]
            queues[i] = [int(request.task_ids[int(np.argmin(np.hypot(*(request.tasks_m - site).T)))])]
        return Assignment(queues)


def _short(**kw):
    return mission_config(time_cap_s=7.5, snapshot_coverages=(0.9,), **kw)


def test_protocols_describe_the_defaults():
    assert ALLOCATORS.names()[0] == "acbba" and ALLOCATORS.get("acbba") is ACBBAAllocator
    assert {"grid", "straight_first"} <= set(PLANNERS.names())
    assert isinstance(FirstTask(), Allocator) and isinstance(GridPlanner(0.5), Planner)
    with pytest.raises(InputError, match="allocator 'acbba' is already registered"):
        register_allocator("acbba", FirstTask)
    with pytest.raises(InputError, match="unknown planner 'nope'"):
        run_trial(OccupancyGrid(np.full((20, 20), FREE, np.uint8), 0.5), _short(), np.random.default_rng(0),
                  planner="nope")


def test_a_fake_allocator_drives_the_robots(town):
    fake = FirstTask()
    log = run_trial(town, _short(), np.random.default_rng(3), allocator=fake)
    assert len(fake.requests) == len(log.series) == 4  # t = 0, 2.5, 5, 7.5
    req = fake.requests[0]
    n_tasks = len(req.task_ids)
    assert req.positions_m.shape == (3, 2) and req.tasks_m.shape == (n_tasks, 2) and req.rewards.shape == (n_tasks,)
    assert req.team_map.shape == town.grid.shape and req.uncertainty.shape == town.grid.shape
    assert np.isfinite(req.travel_time(0, req.positions_m[0], req.tasks_m[:3])).all()
    # the robots drove toward the first task of the first allocation, as told
    target = req.tasks_m[0]
    start, later = log.trajectory_m[0], log.trajectory_m[5]
    assert np.all(np.hypot(*(later - target).T) < np.hypot(*(start - target).T))
    assert (log.series["n_messages"] == 0).all() and log.meta["allocator"].endswith(":FirstTask")
    default = run_trial(town, _short(), np.random.default_rng(3))
    assert "allocator" not in default.meta and not np.array_equal(default.trajectory_m, log.trajectory_m)


def test_a_registered_allocator_is_found_by_name(town, monkeypatch):
    reg = Registry("allocator")
    reg.register("acbba", ACBBAAllocator)
    monkeypatch.setattr(plugins, "ALLOCATORS", reg)
    register_allocator("nearest-frontier", lambda setup: NearestFrontier())
    log = run_trial(town, _short(), np.random.default_rng(3), allocator="nearest-frontier")
    assert log.meta["allocator"] == "nearest-frontier"
    assert log.series["explored"].iloc[-1] > log.series["explored"].iloc[0]


def test_the_defaults_by_name_give_the_default_trial(town):
    cfg = _short()
    default = run_trial(town, cfg, np.random.default_rng(3))
    named = run_trial(town, cfg, np.random.default_rng(3), allocator="acbba", planner="grid")
    assert named.equals(default)


class StraightPlanner:
    """A planner that ignores the map: the straight line to every goal."""

    def __init__(self, config, world):
        self.offsets = inflation_offsets(config.robot_radius_m, world.resolution_m)
        self.n_plans = 0

    def update(self, observed_cells):
        pass

    def plan(self, start_xy, goal_xy):
        self.n_plans += 1
        return np.array([np.asarray(start_xy, float), np.asarray(goal_xy, float)])

    def travel_time_s(self, start_xy, goals_xy, speed_mps):
        return np.hypot(*(np.asarray(goals_xy) - start_xy).T) / speed_mps


def test_a_fake_planner_plans_and_the_motion_rule_still_keeps_robots_out_of_walls(town):
    made = []

    def factory(config, world):
        made.append(StraightPlanner(config, world))
        return made[-1]

    log = run_trial(town, mission_config(time_cap_s=30.0, snapshot_coverages=(0.9,)), np.random.default_rng(3),
                    planner=factory)
    assert len(made) == 1 and made[0].n_plans > 0
    assert log.meta["planner"].endswith("factory")
    traj = log.trajectory_m.reshape(-1, 2)
    rows, cols = town.grid.world_to_cell(traj[:, 0], traj[:, 1])
    assert np.all(town.grid.cells[rows.astype(int), cols.astype(int)] == FREE)  # straight lines, yet no wall entered
