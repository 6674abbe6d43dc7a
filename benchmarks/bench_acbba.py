"""ACBBA speed and quality: time and messages to converge, and the score against brute force.

Run: ``python benchmarks/run.py acbba``.  Instances: agents and tasks uniform on a 100 m square,
rewards in [0.5, 2], speed 1 m/s, bundle 3, discount 0.95, all-to-all network with 10 ms
latency.  Wall time is one cold ``Team.run`` (best of a few for the small cases) on one core;
"warm" is a re-allocation after the first task of agent 0 is removed and agent 0 moves onto it.
Messages are copies (one per receiver) beside broadcasts.  Targets: 30 x 50 within 0.5 s and
100 x 1000 within 5 s, cold, one core (``OMP_NUM_THREADS=1``); the team re-allocates at every
prediction step of a mission, so a cold run must stay short for teams up to the 30 robots the
CLI accepts.
"""

from __future__ import annotations

import itertools
import sys
import time

import numpy as np

from genexplore.allocation.acbba import ACBBAConfig, NetworkConfig, Task, Team, path_score

SIZES = [(3, 50), (3, 200), (3, 1000), (10, 50), (10, 200), (10, 1000), (30, 50), (30, 200), (30, 1000),
         (100, 1000)]
TARGETS_MS = {(3, 200): 50.0, (30, 50): 500.0, (100, 1000): 5000.0}  # cold wall time, one core


def _instance(seed: int, n_agents: int, n_tasks: int, size_m: float = 100.0):
    rng = np.random.default_rng(seed)
    pos = {a: (float(x), float(y)) for a, (x, y) in enumerate(rng.uniform(0, size_m, (n_agents, 2)))}
    xy = rng.uniform(0, size_m, (n_tasks, 2))
    rewards = rng.uniform(0.5, 2.0, n_tasks)
    tasks = [Task(j, float(x), float(y), float(r)) for j, ((x, y), r) in enumerate(zip(xy, rewards))]
    return pos, tasks


def _timed_run(n_agents: int, n_tasks: int, repeats: int):
    best = np.inf
    for _ in range(repeats):
        pos, tasks = _instance(0, n_agents, n_tasks)
        team = Team(pos, ACBBAConfig(), NetworkConfig(), np.random.default_rng(0))
        team.set_tasks(tasks)
        t0 = time.perf_counter()
        alloc = team.run()
        best = min(best, time.perf_counter() - t0)
    first = alloc.paths[0][:1]
    team.remove_tasks(first)
    if first:
        task = next(t for t in tasks if t.task_id == first[0])
        team.set_positions({0: (task.x_m, task.y_m)})
    t0 = time.perf_counter()
    warm = team.run()
    return best, alloc, time.perf_counter() - t0, warm


def _optimum(pos, tasks, cfg: ACBBAConfig) -> float:
    travel = lambda a, b: np.hypot(*(np.asarray(b, float) - np.asarray(a, float)).T) / cfg.speed_mps  # noqa: E731
    xy = {t.task_id: (t.x_m, t.y_m) for t in tasks}
    rew = {t.task_id: t.reward for t in tasks}
    agents = sorted(pos)
    best_path: dict = {}
    best = 0.0
    for assign in itertools.product(range(len(agents) + 1), repeat=len(tasks)):
        groups = [tuple(t.task_id for t, a in zip(tasks, assign) if a == k) for k in range(len(agents))]
        if any(len(g) > cfg.bundle_size for g in groups):
            continue
        total = 0.0
        for k, g in enumerate(groups):
            if (k, g) not in best_path:
                best_path[(k, g)] = max(
                    path_score(pos[agents[k]], np.array([xy[j] for j in p]).reshape(-1, 2), [rew[j] for j in p],
                               cfg.discount, travel)
                    for p in itertools.permutations(g)
                ) if g else 0.0
            total += best_path[(k, g)]
        best = max(best, total)
    return best


def optimality_ratios(n_instances: int = 40) -> np.ndarray:
    """ACBBA total score / brute-force optimum on 2-3 agents and 3-6 tasks (30 m square, 1 m/s)."""
    cfg = ACBBAConfig()
    ratios = []
    for s in range(n_instances):
        pos, tasks = _instance(1000 + s, 2 + s % 2, 3 + s % 4, size_m=30.0)
        team = Team(pos, cfg, NetworkConfig(), np.random.default_rng(s))
        team.set_tasks(tasks)
        alloc = team.run()
        ratios.append(alloc.total_score / _optimum(pos, tasks, cfg))
    return np.array(ratios)


def convergence_sweep(jitter_s: float) -> tuple[int, int, int]:
    """Cold runs on the default network (``latency_jitter_s`` as given) over 2/3/5 agents x
    5/10/20 tasks x 15 seeds: (converged, instances, most messages of one run)."""
    done, total, most = 0, 0, 0
    for n_agents, n_tasks, seed in itertools.product((2, 3, 5), (5, 10, 20), range(15)):
        pos, tasks = _instance(seed, n_agents, n_tasks)
        team = Team(pos, ACBBAConfig(), NetworkConfig(latency_jitter_s=jitter_s), np.random.default_rng(seed))
        team.set_tasks(tasks)
        alloc = team.run(max_messages=50_000)
        done += alloc.converged
        total += 1
        most = max(most, alloc.n_messages)
    return done, total, most


def _target(op: str, value: float, unit: str = "") -> dict:
    text = f"{op} {value:g}{' ' + unit if unit else ''}"
    return {"target": text, "target_op": op, "target_value": value}


def run() -> list[dict]:
    rows: list[dict] = []
    for n_agents, n_tasks in SIZES:
        repeats = 5 if n_agents * n_tasks <= 2000 else 1
        wall, alloc, warm_wall, warm = _timed_run(n_agents, n_tasks, repeats)
        name = f"{n_agents} agents x {n_tasks} tasks"
        target_ms = TARGETS_MS.get((n_agents, n_tasks))
        row = {"name": f"{name}: wall", "value": wall * 1e3, "unit": "ms",
               "note": f"converged={alloc.converged}, sim {alloc.sim_time_s * 1e3:.0f} ms, "
                       f"{alloc.n_messages} copies"}
        if target_ms is not None:
            row.update(_target("<=", target_ms, "ms"))
        rows.append(row)
        rows.append({"name": f"{name}: messages", "value": alloc.n_messages, "unit": "copies",
                     "note": f"{alloc.n_broadcasts} broadcasts"})
        rows.append({"name": f"{name}: warm re-run", "value": warm_wall * 1e3, "unit": "ms",
                     "note": f"{warm.n_messages} copies, converged={warm.converged}"})
    for jitter_s in (0.0, 0.01):
        done, total, most = convergence_sweep(jitter_s)
        rows.append({"name": f"sweep, jitter {jitter_s * 1e3:.0f} ms: converged", "value": done, "unit": "runs",
                     **_target(">=", total, "runs"), "note": f"{total} instances; most messages in one run: {most}"})
    ratios = optimality_ratios()
    rows.append({"name": "score / brute-force optimum: mean", "value": float(ratios.mean()), "unit": "",
                 **_target(">=", 0.5), "note": f"CBBA bound; {len(ratios)} instances, 2-3 agents, 3-6 tasks"})
    rows.append({"name": "score / brute-force optimum: min", "value": float(ratios.min()), "unit": "",
                 "note": f"optimal in {int(np.sum(ratios > 1 - 1e-9))} of {len(ratios)}"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row, file=sys.stdout)
