"""A communication range that splits the team: ACBBA messages only travel over chains of robots
within ``network.range_m`` of each other, and each group keeps allocating among itself."""

from __future__ import annotations

import numpy as np

from genexplore.allocation.acbba import NetworkConfig
from genexplore.mission.loop import Simulation
from genexplore.mission.world import mission_streams
from genexplore.predictors import load_predictor

from .conftest import mission_config


class _Recording(Simulation):
    """Records, at every allocation, the connected groups of the team and each robot's queue."""

    def allocate(self) -> None:
        super().allocate()
        if not hasattr(self, "record"):
            self.record = []
        groups = self.team.network.components(sorted(self.team.agents), self.team._positions())
        self.record.append((groups, [len(r.queue) for r in self.robots], len(self.pool.ids)))


def _simulate(town, starts_m, range_m, seed=0):
    cfg = mission_config(n_robots=len(starts_m), time_cap_s=150.0, stop_coverage=0.9,
                         snapshot_coverages=(0.2,), network=NetworkConfig(range_m=range_m))
    streams = mission_streams(np.random.default_rng(seed)).simulation
    sim = _Recording(town.grid, cfg, load_predictor("prior"), np.asarray(starts_m, dtype=float),
                     None, streams)
    return sim, sim.run()


def _corners(town):
    g = town.grid
    return [g.cell_to_world(1, 1), g.cell_to_world(g.shape[0] - 2, g.shape[1] - 2)]


def test_robots_out_of_range_explore_as_two_groups(town):
    starts = _corners(town)  # about 40 m apart on the 30 m town
    sim, log = _simulate(town, starts, range_m=5.0)
    assert log.meta["end_reason"] == "coverage"
    assert log.series["converged"].all()
    # the robots were never within 5 m: no message ever crossed, yet both were always busy
    gap = np.linalg.norm(log.trajectory_m[:, 0] - log.trajectory_m[:, 1], axis=-1)
    assert gap.min() > 5.0
    assert int(log.series["n_messages"].iloc[-1]) == 0
    for groups, queues, n_tasks in sim.record[:-1]:
        assert groups == [[0], [1]]
        assert all(q > 0 for q in queues) or n_tasks < 2
    travelled = np.linalg.norm(np.diff(log.trajectory_m, axis=0), axis=-1).sum(axis=0)
    assert (travelled > 10.0).all()


def test_a_team_that_drifts_apart_keeps_exploring(town):
    g = town.grid
    starts = [g.cell_to_world(1, 1), g.cell_to_world(1, 7)]  # 3 m apart: in range at first
    sim, log = _simulate(town, starts, range_m=4.0)
    assert log.meta["end_reason"] == "coverage"
    groups = [rec[0] for rec in sim.record]
    assert groups[0] == [[0, 1]] and [[0], [1]] in groups  # the team did split
    # every robot had a task at every allocation while there were tasks to share
    for _, queues, n_tasks in sim.record[:-1]:
        assert all(q > 0 for q in queues) or n_tasks < 2
    # messages crossed while they were together
    assert int(log.series["n_messages"].iloc[-1]) > 0


def test_without_a_range_the_same_starts_stay_one_group(town):
    sim, log = _simulate(town, _corners(town), range_m=None)
    assert all(rec[0] == [[0, 1]] for rec in sim.record)
    assert int(log.series["n_messages"].iloc[-1]) > 0
