import numpy as np
import pytest

from genexplore.allocation.acbba import (
    ACBBAConfig,
    Agent,
    Message,
    NetworkConfig,
    Task,
    Team,
    path_score,
    straight_line_travel,
)
from genexplore.allocation.acbba.agent import NONE
from tests.helpers.acbba import brute_force_optimum, check_allocation, make_team, property_team, random_instance


def msg(sender, sent, ids, bids, winners, stamps):
    return Message(sender, sent, np.array(ids), np.array(bids, float), np.array(winners), np.array(stamps, float))


def _holder(task_xy=(1.0, 0.0)):
    """Agent 0 alone with one task it bids on (1 s away, discount 0.9, reward 1: bid 0.9)."""
    agent = Agent(0, (0.0, 0.0), ACBBAConfig(bundle_size=1, discount=0.9), straight_line_travel(1.0))
    agent.add_tasks([Task(7, *task_xy, 1.0)])
    agent.build_bundle(0.0)
    assert agent.bundle == [0] and agent.y[0] == pytest.approx(0.9)
    return agent


def test_registers_keep_the_latest_copy_per_owner_and_derive_the_winner():
    agent = _holder()
    # a lower bid of agent 2 is recorded but does not take the task
    assert agent.receive(msg(1, 0.5, [7], [0.5], [2], [0.5]), now=0.51) == [(0, agent.row[2])]
    assert (agent.z[0], agent.bundle) == (0, [0])
    # a copy of my own register, or an older copy of agent 2's, changes nothing
    assert agent.receive(msg(1, 0.6, [7], [0.0], [0], [9.0]), now=0.61) == []
    assert agent.receive(msg(3, 0.7, [7], [0.8], [2], [0.4]), now=0.71) == []
    assert agent.bids[agent.row[2], 0] == 0.5
    # an equal bid of a higher id loses the tie, of a lower id wins it
    agent.receive(msg(1, 0.8, [7], [0.9], [5], [0.8]), now=0.81)
    assert agent.z[0] == 0 and agent.bundle == [0]
    agent = Agent(3, (0.0, 0.0), ACBBAConfig(bundle_size=1, discount=0.9), straight_line_travel(1.0))
    agent.add_tasks([Task(7, 1.0, 0.0, 1.0)])
    agent.build_bundle(0.0)
    out = agent.receive(msg(1, 0.8, [7], [0.9], [1], [0.8]), now=0.81)
    assert (agent.z[0], agent.t[0], agent.bundle) == (1, 0.8, [])
    assert set(out) == {(0, agent.row[1]), (0, 0)}  # agent 1's bid and my withdrawal
    assert agent.bids[0, 0] == 0.0 and agent.stamps[0, 0] == 0.81


def test_withdrawn_bid_never_comes_back_from_a_stale_relay():
    """The zero-jitter livelock: an owner outbid by a stale copy of a bid its rival had
    already withdrawn re-stamped that copy, so it outlived the withdrawal and circulated
    forever.  Now only the rival's own later write can replace the rival's bid."""
    agent = _holder()
    agent.receive(msg(1, 1.0, [7], [5.0], [2], [1.0]), now=1.01)  # agent 2 outbids me
    assert (agent.z[0], agent.bundle) == (2, [])
    agent.receive(msg(2, 2.0, [7], [0.0], [2], [2.0]), now=2.01)  # agent 2 withdraws it
    assert (agent.z[0], agent.bundle) == (0, [0])  # I take the task back
    # a relayed copy of agent 2's old bid arrives late: it is older than the withdrawal
    assert agent.receive(msg(3, 2.5, [7], [5.0], [2], [1.0]), now=2.51) == []
    assert (agent.z[0], agent.bundle) == (0, [0])


def _agent(bundle_size=3):
    cfg = ACBBAConfig(bundle_size=bundle_size, discount=0.9)
    agent = Agent(0, (0.0, 0.0), cfg, straight_line_travel(1.0))
    agent.add_tasks([Task(10, 1.0, 0.0, 1.0), Task(11, 2.0, 0.0, 1.0), Task(12, 3.0, 0.0, 1.0),
                     Task(13, 0.0, 5.0, 0.2)])
    return agent


def test_stale_message_does_not_overwrite_newer_and_stamps_follow_the_decision():
    """Bug 1 of public ports: timestamps updated before conflict resolution."""
    agent = _agent()
    agent.build_bundle(0.0)
    j = agent.index[13]
    assert agent.z[j] == NONE
    agent.receive(msg(1, 2.0, [13], [0.5], [1], [2.0]), now=2.01)
    assert (agent.z[j], agent.t[j]) == (1, 2.0)  # the sender's stamp, not the arrival time
    # an older message from the same agent arrives late (reordered): it must not win
    out = agent.receive(msg(1, 1.0, [13], [0.9], [1], [1.0]), now=2.05)
    assert (agent.y[j], agent.t[j]) == (0.5, 2.0) and out == []


def test_tasks_after_an_outbid_task_are_released():
    """Bug 2: later bundle tasks kept with bids computed on a path that no longer exists."""
    agent = _agent(bundle_size=3)
    agent.build_bundle(0.0)
    first = agent.bundle[0]
    old = {int(agent.ids[j]): float(agent.y[j]) for j in agent.bundle}
    agent.receive(msg(1, 1.0, [int(agent.ids[first])], [5.0], [1], [1.0]), now=1.5)
    assert first not in agent.bundle
    # everything after the lost task was released and bid again from the new path
    for j in agent.bundle:
        assert agent.t[j] == pytest.approx(1.5)
    travel = lambda a, b: np.hypot(*(np.asarray(b) - np.asarray(a)).T)
    ref = path_score(agent.position, agent.xy[agent.path], agent.rewards[agent.path], 0.9, travel)
    assert sum(agent.gains) == pytest.approx(ref)
    assert set(old) - {int(agent.ids[first])} >= {int(agent.ids[j]) for j in agent.bundle} - {13}


def test_news_travels_past_one_hop_on_a_line():
    """Bug 3: no rebroadcast after consensus, so a line of agents never agrees."""
    pos = {a: (10.0 * a, 0.0) for a in range(6)}
    tasks = [Task(0, 51.0, 0.0, 1.0), Task(1, 49.0, 1.0, 1.0), Task(2, -1.0, 0.0, 1.0)]
    team = Team(pos, ACBBAConfig(bundle_size=1), NetworkConfig(topology="line"), np.random.default_rng(0))
    team.set_tasks(tasks)
    alloc = team.run()
    assert alloc.converged
    # agent 0 learns who holds the task at the far end (five hops away)
    assert team.agent_views()[0][0] == 5
    assert alloc.winners == {0: 5, 1: 4, 2: 0}
    check_allocation(team, alloc)


def test_same_seed_same_allocation_and_trace():
    net = NetworkConfig(latency_jitter_s=0.02, loss_prob=0.2)
    runs = []
    for _ in range(2):
        team, _, _ = make_team(5, 4, 12, net=net, record_trace=True)
        runs.append(team.run())
    assert runs[0].trace == runs[1].trace and len(runs[0].trace) > 0
    assert runs[0].paths == runs[1].paths and runs[0].n_messages == runs[1].n_messages
    team, _, _ = make_team(5, 4, 12, net=net, record_trace=True)
    team.network.rng = np.random.default_rng(99)
    assert team.run().trace != runs[0].trace


def optimality_ratios(n_instances=12, seed0=0):
    ratios = []
    for s in range(n_instances):
        n_agents, n_tasks = 2 + s % 2, 4 + s % 3
        cfg = ACBBAConfig(bundle_size=3, discount=0.95, speed_mps=10.0)
        pos, tasks = random_instance(seed0 + s, n_agents, n_tasks, size_m=60.0)
        team = Team(pos, cfg, NetworkConfig(), np.random.default_rng(s))
        team.set_tasks(tasks)
        alloc = team.run()
        assert alloc.converged
        best = brute_force_optimum(pos, tasks, cfg)
        ratios.append(alloc.total_score / best)
    return np.array(ratios)


def test_score_close_to_brute_force_optimum():
    ratios = optimality_ratios()
    assert ratios.max() <= 1.0 + 1e-9
    assert ratios.min() >= 0.5  # CBBA's guarantee
    assert ratios.mean() >= 0.85


@pytest.mark.parametrize(
    "seed, n_agents, n_tasks, bundle_size, discount, jitter, topology",
    [
        (4, 4, 14, 4, 0.988121852853852, 0.0, "line"),
        (68, 3, 7, 3, 0.8367611359926186, 0.0, "line"),
        (217, 4, 12, 4, 0.8655219540145358, 0.0, "line"),
        (493, 5, 12, 4, 0.8447428056935187, 0.0, "line"),
        (609, 5, 10, 3, 0.7937297335240237, 0.0, "all"),
        (846, 3, 12, 3, 0.7357549485001883, 0.01, "line"),
    ],
)
def test_instances_that_never_settled(seed, n_agents, n_tasks, bundle_size, discount, jitter, topology):
    """Found by sweeping the property test's instances, mostly with zero jitter (every copy
    of a broadcast arrives at the same instant): a withdrawn bid, re-stamped by the agent it
    outbid, kept circulating (thousands of messages until ``max_time_s``)."""
    team, _ = property_team(seed, n_agents, n_tasks, bundle_size, discount, jitter, topology)
    alloc = team.run(max_time_s=30.0, max_messages=20_000)
    assert alloc.converged and alloc.n_messages < 2_000
    check_allocation(team, alloc)


@pytest.mark.parametrize("seed", [17, 21])
def test_default_network_instances_settle(seed):
    """5 agents, 10 tasks, default (zero-jitter) network: the author's sweep found one such
    instance that never settled; these two never settled before the fix."""
    team, _, _ = make_team(seed, 5, 10)
    alloc = team.run(max_messages=20_000)
    assert alloc.converged and alloc.n_messages < 2_000
    check_allocation(team, alloc)
