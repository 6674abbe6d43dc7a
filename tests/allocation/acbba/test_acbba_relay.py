"""Relaying through teammates, a communication range that splits the team, and the one
broadcast per agent per instant."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from genexplore.allocation.acbba import (
    ACBBAConfig,
    Agent,
    Message,
    Network,
    NetworkConfig,
    Task,
    Team,
    straight_line_travel,
)
from tests.helpers.acbba import check_allocation, make_team

LINE = {0: (0.0, 0.0), 1: (10.0, 0.0), 2: (20.0, 0.0)}  # ends 20 m apart, each 10 m from the middle


def _views_agree(team, group):
    views = team.agent_views()
    return all(views[a] == views[group[0]] for a in group)


def test_reach_relays_through_the_middle_agent_with_latency_per_hop():
    net = Network(NetworkConfig(latency_s=0.01, range_m=15.0), np.random.default_rng(0))
    pos = {a: np.array(xy) for a, xy in LINE.items()}
    assert net.neighbours(0, [0, 1, 2], pos) == [1]  # agent 2 is out of range of agent 0
    assert net.reach(0, [0, 1, 2], pos) == ([1, 2], [1, 2])
    delays, arrives = net.transmit(2, [1, 2])
    assert np.allclose(delays, [0.01, 0.02]) and arrives.all()
    # without the middle agent nothing links the ends
    assert net.reach(0, [0, 2], pos) == ([], [])
    assert net.components([0, 1, 2], {**pos, 1: np.array([10.0, 50.0])}) == [[0], [1], [2]]


def test_end_agents_out_of_range_learn_each_others_bids_via_the_middle():
    tasks = [Task(0, 21.0, 0.0, 1.0), Task(1, -1.0, 0.0, 1.0), Task(2, 10.0, 1.0, 1.0)]
    team = Team(LINE, ACBBAConfig(bundle_size=1), NetworkConfig(range_m=15.0), np.random.default_rng(0),
                record_trace=True)
    team.set_tasks(tasks)
    alloc = team.run()
    assert alloc.converged
    assert alloc.winners == {0: 2, 1: 0, 2: 1}
    views = team.agent_views()
    assert views[0][0] == 2 and views[2][1] == 0  # each end knows what the other end holds
    # agent 0 never hears agent 2 directly, yet a copy of agent 2's broadcast reached it
    assert team.network.neighbours(0, [0, 1, 2], team._positions()) == [1]
    assert (2, 0) in {(s, r) for _, s, r, ok, _ in alloc.trace if ok}
    check_allocation(team, alloc)


def test_a_team_split_by_range_allocates_within_each_group_and_merges_again():
    pos = {0: (0.0, 0.0), 1: (3.0, 0.0), 2: (6.0, 0.0), 3: (9.0, 0.0)}
    tasks = [Task(j, float(x), 2.0, 1.0) for j, x in enumerate(np.linspace(-5.0, 14.0, 8))]
    cfg = ACBBAConfig(bundle_size=4)
    team = Team(pos, cfg, NetworkConfig(range_m=5.0), np.random.default_rng(1))
    team.set_tasks(tasks)
    alloc = team.run()
    assert alloc.converged
    check_allocation(team, alloc)  # one group (a chain of 3 m links): one allocation
    whole = dict(alloc.winners)
    # pull the pairs 100 m apart: {0, 1} and {2, 3} cannot hear each other
    team.set_positions({0: (-100.0, 0.0), 1: (-97.0, 0.0), 2: (106.0, 0.0), 3: (109.0, 0.0)})
    alloc = team.run()
    assert alloc.converged
    for group in ([0, 1], [2, 3]):
        assert _views_agree(team, group)
        view = team.agent_views()[group[0]]
        # the group holds every task itself (8 tasks, 2 x 4 slots): nothing is left to the
        # other group, whose bids it can no longer hear
        assert sorted(view) == list(range(8)) and set(view.values()) <= set(group)
        for a in group:
            agent = team.agents[a]
            assert sorted(int(agent.ids[j]) for j in agent.bundle) == sorted(j for j, w in view.items() if w == a)
    # together again: one allocation, no task held twice
    team.set_positions(pos)
    alloc = team.run()
    assert alloc.converged
    check_allocation(team, alloc)
    assert set(alloc.winners) == set(whole)


def test_one_broadcast_per_agent_per_instant():
    """On the default network every copy of a round arrives at one instant: each agent merges
    them all, repairs once and sends what it rewrote once."""
    team, _, _ = make_team(0, 10, 40, record_trace=True)
    alloc = team.run()
    assert alloc.converged
    sends = [(t, s) for t, s, _, _, _ in alloc.trace]
    # a broadcast is 9 copies (one per teammate) and no agent broadcasts twice at one instant
    assert alloc.n_messages == 9 * alloc.n_broadcasts
    assert len({(t, s) for t, s in sends}) == alloc.n_broadcasts
    check_allocation(team, alloc)


def _msg(sender, ids, bids, winners, stamps):
    return Message(sender, 0.0, np.array(ids, dtype=np.int64), np.array(bids, float),
                   np.array(winners, dtype=np.int64), np.array(stamps, float))


def _random_message(rng, n, sender):
    """``n`` distinct registers (task ids 0..29, a few unknown; owners 1..5)."""
    keys = rng.choice(30 * 5, n, replace=False)
    return _msg(sender, (keys % 30).tolist(), rng.uniform(0, 2, n).round(1).tolist(),
                (1 + keys // 30).tolist(), rng.uniform(0, 5, n).tolist())


@pytest.mark.parametrize("seed", range(4))
def test_vectorised_merge_matches_entry_by_entry(seed):
    """Long messages (full state) are merged in one vectorised pass, short ones entry by entry:
    the same registers, winners and returned registers either way."""
    rng = np.random.default_rng(seed)
    tasks = [Task(j, float(j), 0.0, 1.0) for j in range(26)]
    batch = [_random_message(rng, int(rng.integers(1, 80)), 9) for _ in range(6)]
    few, many = (Agent(0, (0.0, 0.0), ACBBAConfig(), straight_line_travel(1.0)) for _ in range(2))
    for agent in (few, many):
        agent.add_tasks(tasks)
        agent.build_bundle(0.0)
        agent.set_out_of_reach([4])  # agent 4's bids are kept but win nothing
    for m in batch:
        a, b = few._merge_few(m), many._merge_many(m)
        # register rows are numbered as owners are first heard of: compare by owner
        assert [(j, int(few.owners[r])) for j, r in a] == [(j, int(many.owners[r])) for j, r in b]
        assert np.array_equal(few.z, many.z) and np.array_equal(few.y, many.y)
    assert set(few.row) == set(many.row)
    for owner in few.row:
        assert np.array_equal(few.bids[few.row[owner]], many.bids[many.row[owner]])
        assert np.array_equal(few.stamps[few.row[owner]], many.stamps[many.row[owner]])
    assert 4 not in few.z.tolist() and np.any(few.bids[few.row[4]] > 0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n_agents=st.integers(2, 6), n_tasks=st.integers(1, 12),
       range_m=st.floats(5.0, 40.0), moves=st.integers(0, 2))
def test_every_group_settles_on_its_own_allocation(seed, n_agents, n_tasks, range_m, moves):
    """Random agents in a 50 m square under a range, moved up to twice: each connected group
    agrees on every winner, winners are group members, no member's task is held twice and
    every member's bundle is what the group thinks it wins."""
    rng = np.random.default_rng(seed)
    pos = {a: tuple(rng.uniform(0, 50, 2)) for a in range(n_agents)}
    tasks = [Task(j, *map(float, rng.uniform(0, 50, 2)), float(rng.uniform(0.1, 3))) for j in range(n_tasks)]
    team = Team(pos, ACBBAConfig(bundle_size=2, speed_mps=5.0), NetworkConfig(range_m=range_m), rng)
    team.set_tasks(tasks)
    for step in range(moves + 1):
        if step:
            team.set_positions({a: tuple(rng.uniform(0, 50, 2)) for a in range(n_agents)})
        alloc = team.run(max_time_s=30.0)
        assert alloc.converged
        views = team.agent_views()
        for group in team.network.components(sorted(team.agents), team._positions()):
            view = views[group[0]]
            assert all(views[a] == view for a in group)
            held = {}
            for a in group:
                for j in team.agents[a].bundle:
                    task_id = int(team.agents[a].ids[j])
                    assert task_id not in held
                    held[task_id] = a
            assert {j: w for j, w in view.items() if w >= 0} == held
            room = sum(2 - len(team.agents[a].bundle) for a in group)
            if room:
                assert len(held) == n_tasks  # every task taken while the group has room


def test_a_range_alone_needs_no_periodic_rebroadcast():
    """Positions change only between runs, and agents back in reach send each other their whole
    state when the next run starts, so only a lossy network pays for periodic rebroadcasts."""
    rng = np.random.default_rng(0)
    assert Team(LINE, ACBBAConfig(), NetworkConfig(range_m=15.0), rng).rebroadcast_period_s == 0.0
    assert Team(LINE, ACBBAConfig(), NetworkConfig(range_m=15.0, loss_prob=0.1), rng).rebroadcast_period_s > 0
    # two agents apart, then together: the joined run starts with a state exchange
    team = Team({0: (0.0, 0.0), 1: (100.0, 0.0)}, ACBBAConfig(bundle_size=1), NetworkConfig(range_m=15.0), rng)
    team.set_tasks([Task(0, 50.0, 0.0, 1.0)])
    apart = team.run()
    assert apart.converged and apart.n_messages == 0 and {a: len(p) for a, p in apart.paths.items()} == {0: 1, 1: 1}
    team.set_positions({1: (10.0, 0.0)})
    together = team.run()
    assert together.converged and together.winners == {0: 1}  # agent 1 is nearer now
    assert sum(len(p) for p in together.paths.values()) == 1
