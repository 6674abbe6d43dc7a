"""Two agents exactly at the communication range: linked.

``NetworkConfig.range_m`` says a link needs the two agents "within this distance" and the CLI
says robots exchange messages "only within this many metres"; the network reads that as
``distance <= range_m``: the range itself is in (as the task pool's ``reach_radius_m`` is).
These tests pin that bound on distances that are exact in binary floating point, so that
``<`` and ``<=`` give different answers and rounding gives none."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.allocation.acbba import ACBBAConfig, Network, NetworkConfig, Task, Team


def _net(range_m: float, **kw) -> Network:
    return Network(NetworkConfig(range_m=range_m, **kw), np.random.default_rng(0))


@pytest.mark.parametrize("gap", [(10.0, 0.0), (0.0, 10.0), (6.0, 8.0), (-8.0, -6.0)])
def test_agents_exactly_at_the_range_hear_each_other(gap):
    pos = {0: np.array([1.0, 2.0]), 1: np.array([1.0, 2.0]) + gap}
    assert float(np.sum((pos[1] - pos[0]) ** 2)) == 100.0  # exactly 10 m apart
    net = _net(10.0)
    assert net.neighbours(0, [0, 1], pos) == [1] and net.neighbours(1, [0, 1], pos) == [0]
    assert net.reach(0, [0, 1], pos) == ([1], [1])
    assert net.components([0, 1], pos) == [[0, 1]]
    # one step beyond the range: cut
    far = _net(float(np.nextafter(10.0, 0.0)))
    assert far.neighbours(0, [0, 1], pos) == [] and far.components([0, 1], pos) == [[0], [1]]


@pytest.mark.parametrize("topology", ["all", "line", {0: [1], 1: [2]}])
def test_a_chain_of_links_exactly_at_the_range_relays(topology):
    # 0 -- 1 -- 2 in a line 5 m apart (0 and 2 are 10 m apart): each link is at the range
    pos = {a: np.array([5.0 * a, 0.0]) for a in range(3)}
    net = _net(5.0, topology=topology)
    assert net.neighbours(1, [0, 1, 2], pos) == [0, 2]
    assert net.reach(0, [0, 1, 2], pos) == ([1, 2], [1, 2])
    assert net.components([0, 1, 2], pos) == [[0, 1, 2]]
    beyond = _net(float(np.nextafter(5.0, 0.0)), topology=topology)
    assert beyond.components([0, 1, 2], pos) == [[0], [1], [2]]


def test_a_team_exactly_at_the_range_allocates_as_one_group():
    # two agents 4 m apart (range 4 m) and two tasks beside agent 0 that it alone cannot hold
    # (bundle size 1): one group shares them out; cut apart, each agent keeps its own view
    pos = {0: (0.0, 0.0), 1: (4.0, 0.0)}
    tasks = [Task(0, 0.0, 1.0, 1.0), Task(1, 0.0, -1.0, 1.0)]
    for range_m, groups in ((4.0, [[0, 1]]), (float(np.nextafter(4.0, 0.0)), [[0], [1]])):
        team = Team(pos, ACBBAConfig(bundle_size=1), NetworkConfig(range_m=range_m), np.random.default_rng(0))
        team.set_tasks(tasks)
        alloc = team.run()
        assert alloc.converged
        assert team.network.components([0, 1], {a: np.array(p) for a, p in pos.items()}) == groups
        if len(groups) == 1:
            assert sorted(alloc.winners.values()) == [0, 1]  # one task each
        else:
            assert alloc.n_messages == 0  # nobody heard anybody
