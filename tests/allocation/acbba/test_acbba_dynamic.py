import numpy as np
import pytest

from genexplore.allocation.acbba import ACBBAConfig, NetworkConfig, Task, Team
from tests.helpers.acbba import check_agreement, check_allocation, make_team, property_team


def test_converges_under_loss_delays_and_a_line():
    net = NetworkConfig(latency_s=0.01, latency_jitter_s=0.03, loss_prob=0.3, topology="line")
    for seed in range(3):
        team, _, _ = make_team(seed, 5, 20, net=net)
        alloc = team.run(max_time_s=60.0)
        assert alloc.converged and alloc.n_lost > 0
        check_allocation(team, alloc)


def test_dropped_agent_tasks_are_won_by_others():
    team, _, tasks = make_team(1, 3, 6)
    alloc = team.run()
    victim = max(alloc.paths, key=lambda a: len(alloc.paths[a]))
    lost = set(alloc.paths[victim])
    assert lost
    team.remove_agent(victim)
    alloc = team.run()
    assert alloc.converged and victim not in alloc.paths
    assert lost <= set(alloc.winners) and victim not in alloc.winners.values()
    assert set(alloc.winners) == {t.task_id for t in tasks}  # 2 agents x 3 slots hold all 6
    check_allocation(team, alloc)


def test_new_task_is_taken_up_and_removed_tasks_vanish():
    team, pos, tasks = make_team(2, 3, 15)
    team.run()
    near = pos[0]
    team.add_tasks([Task(100, near[0] + 0.5, near[1], 50.0)])
    alloc = team.run()
    assert alloc.converged and alloc.winners[100] == 0
    done = alloc.paths[0][:1]
    team.remove_tasks(done)
    team.set_positions({0: (near[0] + 0.5, near[1])})
    alloc = team.run()
    assert alloc.converged and not set(done) & set(alloc.winners)
    check_allocation(team, alloc)


def test_reward_changes_and_joining_agent_repair_the_allocation():
    team, pos, tasks = make_team(3, 2, 10)
    alloc = team.run()
    free = next(t for t in tasks if t.task_id not in alloc.winners)
    team.update_rewards({free.task_id: 100.0})
    alloc = team.run()
    assert alloc.converged and free.task_id in alloc.winners
    team.add_agent(7, (free.x_m, free.y_m))
    alloc = team.run()
    assert alloc.converged and alloc.winners[free.task_id] == 7
    check_allocation(team, alloc)


def test_warm_start_needs_fewer_messages():
    team, _, _ = make_team(4, 3, 200)
    cold = team.run()
    team.remove_tasks(cold.paths[0][:1])
    warm = team.run()
    assert warm.converged and warm.n_messages < cold.n_messages
    check_allocation(team, warm)


def test_pluggable_travel_time_is_used_and_cached():
    calls = []

    def manhattan(agent_id, src, dst):
        calls.append(agent_id)
        return np.abs(dst - src).sum(axis=1) / 2.0

    team = Team({0: (0.0, 0.0), 1: (10.0, 0.0)}, ACBBAConfig(), NetworkConfig(), np.random.default_rng(0),
                travel_time=manhattan)
    team.set_tasks([Task(j, float(j), 3.0, 1.0) for j in range(8)])
    alloc = team.run()
    assert alloc.converged and set(calls) == {0, 1}
    # one row per source: the start and each task that entered a path
    assert len(calls) <= 2 * (1 + 8)


def _uphill(agent_id, src, dst):
    """Asymmetric task-to-task times: driving towards larger y takes 1.8 times longer."""
    d = np.asarray(dst, float) - np.asarray(src, float)
    return np.hypot(d[:, 0], d[:, 1]) / 5.0 * (1.0 + 0.8 * (d[:, 1] > 0))


def _robot_geodesic(positions):
    """The mission's kind of travel time: a longer (detour) time from a robot's position,
    straight line from a task, so robot -> task and task -> robot differ."""
    starts = {tuple(map(float, xy)) for xy in positions.values()}

    def travel(agent_id, src, dst):
        d = np.hypot(*(np.asarray(dst, float) - np.asarray(src, float)).T) / 5.0
        return 1.3 * d + 0.5 if tuple(map(float, src)) in starts else d

    return travel


@pytest.mark.parametrize(
    "seed, n_agents, n_tasks, bundle_size, discount, topology",
    [
        (220, 5, 13, 3, 0.9481323313941006, "all"),
        (224, 5, 9, 3, 0.807130446936132, "all"),
        (232, 4, 9, 4, 0.7756727389799917, "all"),
        (265, 4, 6, 3, 0.903775328407913, "line"),
    ],
)
def test_asymmetric_travel_times_still_reach_consensus(seed, n_agents, n_tasks, bundle_size, discount, topology):
    """With zero jitter these instances never settled under uphill travel times (bids made on
    a path that was released kept coming back); bids are capped along the bundle, so the
    consensus needs no symmetry, only the scores become approximate."""
    team, _ = property_team(seed, n_agents, n_tasks, bundle_size, discount, 0.0, topology, travel_time=_uphill)
    alloc = team.run(max_time_s=30.0, max_messages=20_000)
    assert alloc.converged and alloc.n_messages < 5_000
    check_agreement(team, alloc)


def test_robot_to_task_times_may_differ_from_task_to_robot():
    """Only task -> task times are read in both directions; a robot's row is used forward,
    so a geodesic start row with straight-line task legs gives exact path scores."""
    for seed in range(6):
        team, _, _ = make_team(seed, 3, 12)
        travel = _robot_geodesic({a: ag.position for a, ag in team.agents.items()})
        team = Team({a: tuple(ag.position) for a, ag in team.agents.items()}, ACBBAConfig(speed_mps=5.0),
                    NetworkConfig(), np.random.default_rng(seed), travel_time=travel)
        team.set_tasks(make_team(seed, 3, 12)[2])
        alloc = team.run(max_messages=20_000)
        assert alloc.converged
        check_agreement(team, alloc)
        for agent in team.agents.values():
            assert agent.path_score() == pytest.approx(sum(agent.gains), rel=1e-9)
            if agent.path:  # the first leg is the robot's (detour) time
                first = agent.path[0]
                expected = 1.3 * np.hypot(*(agent.xy[first] - agent.position)) / 5.0 + 0.5
                assert agent.cache.row("start", agent.position, agent.xy)[first] == pytest.approx(expected)
