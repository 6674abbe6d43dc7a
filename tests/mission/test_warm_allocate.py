"""The allocate step keeps one ACBBA team for the whole mission (warm start): its agents keep
what they know of each other's bids and their cached travel times between prediction steps,
and an allocation whose inputs did not change gives the same result without a message."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.mission.loop import Simulation
from genexplore.mission.world import mission_streams
from genexplore.predictors import load_predictor

from .conftest import mission_config


def _simulation(town, **kw):
    cfg = mission_config(**kw)
    streams = mission_streams(np.random.default_rng(0)).simulation
    g = town.grid
    starts = np.array([g.cell_to_world(1, 1), g.cell_to_world(1, 5), g.cell_to_world(5, 1)])
    return Simulation(g, cfg, load_predictor("prior"), starts, None, streams)


def _inputs(sim):
    return (list(sim.pool.ids), np.asarray(sim.pool.positions_m()).copy(),
            {a: agent.position.copy() for a, agent in sim.team.agents.items()},
            {j: t.reward for j, t in sim.team.tasks.items()})


@pytest.mark.parametrize("goal_margin", [0.0, 0.25])
def test_same_inputs_same_allocation_without_messages(town, goal_margin):
    sim = _simulation(town, goal_margin=goal_margin)
    team = sim.team
    sim.sense()
    sim.predict()
    sim.update_uncertainty()
    sim.allocate()
    if goal_margin > 0:  # the robots' goals are news to the team the first time: tell it once
        sim.allocate()
    queues, sent, before = [list(r.queue) for r in sim.robots], sim.n_messages, _inputs(sim)
    assert sent > 0 and any(queues)
    views = team.agent_views()
    sim.allocate()  # nothing moved and the map did not change
    after = _inputs(sim)
    assert after[0] == before[0] and np.array_equal(after[1], before[1])
    assert all(np.array_equal(before[2][a], after[2][a]) for a in before[2]) and after[3] == before[3]
    assert sim.team is team  # the same team, warm
    assert [list(r.queue) for r in sim.robots] == queues
    assert sim.n_messages == sent and sim.converged
    assert team.agent_views() == views

