"""Two policies in the exploration environment: random waypoints, and the mission's ACBBA allocation.

The ACBBA policy does what the mission does every prediction period (``genexplore.mission``):
it updates a :class:`~genexplore.allocation.tasks.TaskPool` from the team map (frontier and uncertainty
tasks), prices the tasks with the mission's reward (``generative`` by default) on the
uncertainty field, runs an :class:`~genexplore.allocation.acbba.Team` with geodesic travel times on the
env's planner, and sends every robot toward the first task of its ACBBA path.  Both print the
simulated time at which the predicted map reaches 99 % accuracy over the observable cells
(``pred_acc_observable``, the experiment's metric).

    PYTHONPATH=src python examples/explore_env.py                  # town 0, the default predictor
    PYTHONPATH=src python examples/explore_env.py --town 3 --predictor prior
"""

from __future__ import annotations

import argparse

import numpy as np

from genexplore.env import ExploreParallelEnv


class RandomPolicy:
    def __init__(self, env: ExploreParallelEnv, seed: int):
        for i, agent in enumerate(env.possible_agents):
            env.action_space(agent).seed(seed + i)
        self.env = env

    def __call__(self) -> dict:
        return {a: self.env.action_space(a).sample() for a in self.env.agents}


class AcbbaPolicy:
    """The mission's allocation as a policy (task pool, reward, ACBBA team)."""

    def __init__(self, env: ExploreParallelEnv, seed: int):
        from genexplore.allocation.acbba import Team
        from genexplore.allocation.rewards import make_reward
        from genexplore.allocation.tasks import TaskPool

        m = env.config.mission
        self.env, self.m = env, m
        rng_tasks, rng_net = np.random.default_rng(seed).spawn(2)
        self.pool = TaskPool(env.team_grid, m.tasks, rng_tasks)
        self.reward_fn = make_reward(m.reward, offer={
            "range_m": m.lidar.range_m, "n_rays": m.lidar.n_rays,
            "fallback_weight": m.reward_fallback_weight})
        self.team = Team(self._positions(), m.acbba, m.network, rng_net, travel_time=self._travel_time)

    def _positions(self) -> dict[int, tuple[float, float]]:
        return {i: (float(x), float(y)) for i, (x, y) in enumerate(self.env.positions())}

    def _travel_time(self, agent_id: int, from_xy, to_xy) -> np.ndarray:
        from_xy = np.asarray(from_xy, dtype=np.float64)
        to_xy = np.asarray(to_xy, dtype=np.float64).reshape(-1, 2)
        if np.array_equal(from_xy, self.env.positions()[agent_id]):  # robot -> task: geodesic
            return self.env.planner().travel_time_s(from_xy, to_xy, self.m.speed_mps)
        return np.hypot(*(to_xy - from_xy).T) / self.m.speed_mps

    def __call__(self) -> dict:
        from genexplore.allocation.acbba import Task

        env = self.env
        unc = env.uncertainty
        if unc is None:  # predict=False: every unknown cell is one bit
            unc = (env.team_map == 0).astype(np.float32)
        self.pool.update(env.team_map, env.positions(), unc if self.m.tasks.uncertainty_tasks else None)
        ids = np.asarray(self.pool.ids, dtype=np.int64)
        pos = np.asarray(self.pool.positions_m(), dtype=np.float64).reshape(-1, 2)
        rewards = np.asarray(self.reward_fn(env.team_grid, unc, pos), dtype=np.float64)
        self.team.set_positions(self._positions())
        self.team.set_tasks([Task(int(i), float(p[0]), float(p[1]), float(c)) for i, p, c in zip(ids, pos, rewards)])
        alloc = self.team.run(max_messages=self.m.acbba_max_messages)
        where = dict(zip(ids.tolist(), pos))
        actions = {}
        for i, agent in enumerate(env.possible_agents):
            if agent not in env.agents:
                continue
            path = [t for t in alloc.paths.get(i, []) if int(t) in where]
            actions[agent] = (env.action_toward(agent, where[int(path[0])]) if path
                              else np.zeros(2, dtype=np.float32))
        return actions


def run(policy_cls, args) -> tuple[float | None, float, float]:
    env = ExploreParallelEnv(predictor=args.predictor, town_seed=args.town, max_steps=args.max_steps)
    _, infos = env.reset(seed=args.seed)
    policy = policy_cls(env, args.seed)
    t99 = None
    info = infos["robot_0"]
    while env.agents:
        if t99 is None and info["accuracy"] >= args.target:
            t99 = info["t_s"]
            break
        _, _, _, _, infos = env.step(policy())
        info = infos["robot_0"]
    if t99 is None and info["accuracy"] >= args.target:
        t99 = info["t_s"]
    return t99, info["accuracy"], info["explored"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--town", type=int, default=0, help="town seed (genexplore.world.town.town_from_seed)")
    ap.add_argument("--seed", type=int, default=0, help="episode seed (starts, predictor)")
    ap.add_argument("--predictor", default="default", help="prior, lama, default or a checkpoint folder")
    ap.add_argument("--target", type=float, default=0.99, help="predicted-map accuracy to reach")
    ap.add_argument("--max-steps", type=int, default=160, help="env steps (2.5 s each) before giving up")
    args = ap.parse_args()
    for name, cls in (("random", RandomPolicy), ("acbba", AcbbaPolicy)):
        t, acc, explored = run(cls, args)
        when = f"{t:.1f} s" if t is not None else f"not within {args.max_steps * 2.5:.0f} s"
        print(f"{name:7s} time to {args.target * 100:g} % predicted accuracy: {when} "
              f"(accuracy {acc:.4f}, explored {explored:.3f}; town {args.town}, predictor {args.predictor})")


if __name__ == "__main__":
    main()
