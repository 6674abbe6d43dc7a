"""Shared helpers for the ACBBA tests: random instances and a brute-force optimum."""

from __future__ import annotations

import itertools

import numpy as np

from genexplore.allocation.acbba import ACBBAConfig, NetworkConfig, Task, Team, path_score


def random_instance(seed: int, n_agents: int, n_tasks: int, size_m: float = 100.0):
    rng = np.random.default_rng(seed)
    pos = {a: (float(x), float(y)) for a, (x, y) in enumerate(rng.uniform(0, size_m, (n_agents, 2)))}
    tasks = [
        Task(j, float(x), float(y), float(r))
        for j, (x, y, r) in enumerate(
            np.column_stack([rng.uniform(0, size_m, (n_tasks, 2)), rng.uniform(0.5, 2.0, n_tasks)])
        )
    ]
    return pos, tasks


def make_team(seed, n_agents, n_tasks, config=None, net=None, **kw):
    pos, tasks = random_instance(seed, n_agents, n_tasks)
    team = Team(pos, config or ACBBAConfig(), net or NetworkConfig(), np.random.default_rng(seed), **kw)
    team.set_tasks(tasks)
    return team, pos, tasks


def property_team(seed, n_agents, n_tasks, bundle_size, discount, jitter, topology, travel_time=None):
    """The random instance of the property test: agent ids drawn from 0..9, a 50 m square,
    rewards in [0, 3), speed 5 m/s, 10 ms latency plus ``jitter``."""
    rng = np.random.default_rng(seed)
    pos = {int(a): tuple(map(float, rng.uniform(0, 50, 2))) for a in rng.permutation(10)[:n_agents]}
    tasks = [Task(j, *map(float, rng.uniform(0, 50, 2)), float(rng.uniform(0, 3))) for j in range(n_tasks)]
    cfg = ACBBAConfig(bundle_size=bundle_size, discount=discount, speed_mps=5.0)
    net = NetworkConfig(latency_s=0.01, latency_jitter_s=jitter, topology=topology)
    team = Team(pos, cfg, net, rng, travel_time=travel_time)
    team.set_tasks(tasks)
    return team, tasks


def euclid(speed):
    return lambda a, b: np.hypot(*(np.asarray(b, float) - np.asarray(a, float)).T) / speed


def brute_force_optimum(pos, tasks, config: ACBBAConfig) -> float:
    """Best total score over all assignments of tasks to agents (each path ordered optimally)."""
    travel = euclid(config.speed_mps)
    agents = sorted(pos)
    xy = {t.task_id: (t.x_m, t.y_m) for t in tasks}
    rew = {t.task_id: t.reward for t in tasks}

    def best_path(agent, subset):
        best = 0.0
        for perm in itertools.permutations(subset):
            pts = np.array([xy[j] for j in perm]).reshape(-1, 2)
            best = max(best, path_score(pos[agent], pts, [rew[j] for j in perm], config.discount, travel))
        return best

    cache = {}
    ids = [t.task_id for t in tasks]
    total = 0.0
    for assign in itertools.product(range(len(agents) + 1), repeat=len(ids)):
        groups = [tuple(j for j, a in zip(ids, assign) if a == k) for k in range(len(agents))]
        if any(len(g) > config.bundle_size for g in groups):
            continue
        score = 0.0
        for k, g in enumerate(groups):
            key = (k, g)
            if key not in cache:
                cache[key] = best_path(agents[k], g)
            score += cache[key]
        total = max(total, score)
    return total


def check_agreement(team: Team, alloc) -> None:
    """Whatever the travel times: bundles within size, no task held twice, bids never rising
    along a bundle, and every agent agreeing on every winner."""
    held: dict[int, int] = {}
    for agent_id, agent in team.agents.items():
        assert len(agent.bundle) <= team.config.bundle_size
        assert sorted(agent.bundle) == sorted(agent.path)
        assert all(a >= b for a, b in zip(agent.y[agent.bundle][:-1], agent.y[agent.bundle][1:]))
        for j in agent.bundle:
            task_id = int(agent.ids[j])
            assert task_id not in held, f"task {task_id} held by {held.get(task_id)} and {agent_id}"
            held[task_id] = agent_id
        # the winners kept up to date message by message are those the registers give
        y, z = agent.y.copy(), agent.z.copy()
        agent._derive(np.arange(len(agent.ids)))
        assert np.array_equal(y, agent.y) and np.array_equal(z, agent.z)
    views = team.agent_views()
    first = next(iter(views.values()))
    for view in views.values():
        assert view == first  # everyone agrees on every winner
    assert {j: a for j, a in first.items() if a >= 0} == held == alloc.winners


def check_allocation(team: Team, alloc) -> None:
    """The properties a converged allocation must have (straight-line travel times)."""
    check_agreement(team, alloc)
    cfg = team.config
    for agent_id, agent in team.agents.items():
        # the path score equals the sum of the marginal gains the bundle was built from;
        # bids are those gains capped so they never rise along the bundle
        bids = float(sum(agent.gains))
        assert all(agent.y[j] <= g + 1e-12 for j, g in zip(agent.bundle, agent.gains))
        travel = euclid(cfg.speed_mps)
        ref = path_score(agent.position, agent.xy[agent.path], agent.rewards[agent.path], cfg.discount, travel)
        assert abs(ref - bids) <= 1e-9 * max(1.0, ref)
        assert abs(alloc.scores[agent_id] - ref) <= 1e-9 * max(1.0, ref)
