"""The team: agents, the network between them, and an event-driven simulation of the protocol.

:class:`Team` owns the simulated clock and a priority queue of events (message deliveries and
periodic rebroadcasts, ordered by time then by a sequence number, so runs are deterministic).
It plays the environment: it hands every agent the same task list, moves agents, tells them
when a team-mate drops out or goes out of reach; everything else the agents learn from
messages.  An agent handles each copy as it arrives (merge, repair its bundle) but broadcasts
once per instant: a flush event, sorting after every delivery due at that instant, sends the
registers it rewrote, with their values at that moment.  State persists
between :meth:`Team.run` calls, so a re-allocation after a small change starts warm.

A run cut short (``max_time_s`` or ``max_messages``; the mission caps messages, and a team of
20-30 robots reaches the cap) leaves deliveries and broadcasts pending for the next run.  A
delivery names tasks by id, but a pending broadcast names the sender's registers by task
*column*, and removing tasks renumbers the columns: :meth:`Team.remove_tasks` carries the
pending columns over by task id (the removed tasks are dropped; everyone forgets them), and an
agent that leaves takes its pending broadcast with it (a rejoining agent with the same id has
fresh registers).  Without this the next run broadcast the wrong registers, or indexed past
the end of the shrunken task arrays.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
from collections.abc import Iterable, Mapping

import numpy as np

from genexplore.allocation.acbba.agent import Agent
from genexplore.allocation.acbba.network import Message, Network, NetworkConfig
from genexplore.allocation.acbba.scoring import ACBBAConfig, Task, TravelTime, straight_line_travel
from genexplore.core.config import check_int, check_positive
from genexplore.core.errors import InputError

__all__ = ["Allocation", "Team"]

_DELIVER, _HEARTBEAT, _FLUSH = 0, 1, 2


@dataclasses.dataclass
class Allocation:
    """Result of one :meth:`Team.run`.

    ``paths``: agent -> task ids in driving order; ``winners``: task id -> agent (tasks nobody
    holds are absent); ``bids``: task id -> winning bid; ``scores``: agent -> path score;
    ``converged``: the network went quiet with every connected group of agents agreeing on
    every winner and every agent's bundle matching what the others think it wins;
    ``n_messages``: message copies sent (one per receiver, a relayed copy once, lost ones included);
    ``n_broadcasts``: broadcasts; ``n_lost``: copies lost; ``sim_time_s``: simulated seconds
    this run took; ``trace``: ``(time_s, sender, receiver, delivered, n_entries)`` per copy
    when the team records traces.
    """

    paths: dict[int, list[int]]
    winners: dict[int, int]
    bids: dict[int, float]
    scores: dict[int, float]
    converged: bool
    n_messages: int
    n_broadcasts: int
    n_lost: int
    sim_time_s: float
    trace: list[tuple[float, int, int, bool, int]] | None = None

    @property
    def total_score(self) -> float:
        return float(sum(self.scores.values()))


class Team:
    """A team of ACBBA agents over a simulated network.

    ``agent_positions``: ``{agent_id: (x_m, y_m)}``; ``travel_time``: see
    :mod:`genexplore.allocation.acbba.scoring` (default: straight line at ``config.speed_mps``);
    ``record_trace``: keep every message copy in :attr:`Allocation.trace`.
    """

    def __init__(
        self,
        agent_positions: Mapping[int, tuple[float, float]],
        config: ACBBAConfig | None = None,
        network_config: NetworkConfig | None = None,
        rng: np.random.Generator | None = None,
        travel_time: TravelTime | None = None,
        *,
        record_trace: bool = False,
    ) -> None:
        if rng is None:
            raise InputError("rng: pass a numpy.random.Generator (explicit randomness)")
        if not isinstance(rng, np.random.Generator):
            raise InputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.config = config or ACBBAConfig()
        self.network_config = network_config or NetworkConfig()
        self.network = Network(self.network_config, rng)
        self.travel_time = travel_time or straight_line_travel(self.config.speed_mps)
        self.record_trace = record_trace
        self.time_s = 0.0
        self.agents: dict[int, Agent] = {}
        self.tasks: dict[int, Task] = {}
        self._events: list[tuple[float, int, int, object]] = []
        self._seq = itertools.count()
        self._in_flight = 0
        self._dirty: dict[int, str] = {}  # agent -> "build" | "replan"
        self._send_state: set[int] = set()
        # agents that took news during the current instant -> the task indices of their own
        # registers they rewrote: broadcast once, after every copy due at that instant
        self._pending: dict[int, dict[int, None]] = {}
        self._reach: dict[int, tuple[list[int], list[int]]] = {}  # per run: who hears whom
        self._trace: list[tuple[float, int, int, bool, int]] = []
        for agent_id, pos in agent_positions.items():
            self._new_agent(int(agent_id), pos)
        if not self.agents:
            raise InputError("agent_positions: need at least one agent")
        for agent in self.agents.values():
            agent.reserve_rows(len(self.agents))
        period = self.config.rebroadcast_period_s
        if period is None:
            net = self.network_config
            # a range alone needs no repair: positions only change between runs, and teammates
            # coming back into reach exchange their whole state when the next run starts
            lossy = net.loss_prob > 0
            period = 5 * net.latency_s + net.latency_jitter_s if lossy else 0.0
            if lossy and period <= 0:
                period = 0.05
        self.rebroadcast_period_s = float(period)
        quiet = self.config.quiet_time_s
        self.quiet_time_s = float(quiet) if quiet is not None else 2.0 * self.rebroadcast_period_s

    # ------------------------------------------------------------------ environment
    def _new_agent(self, agent_id: int, pos: tuple[float, float]) -> None:
        if agent_id in self.agents:
            raise InputError(f"agent {agent_id} is already in the team")
        xy = np.asarray(pos, dtype=float)
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise InputError(f"agent {agent_id}: position must be a finite (x, y), got {pos!r}")
        agent = Agent(agent_id, (float(xy[0]), float(xy[1])), self.config, self.travel_time)
        agent.add_tasks(self.tasks.values())
        self.agents[agent_id] = agent
        self._dirty[agent_id] = "replan"

    def _mark(self, agent_id: int, what: str) -> None:
        if self._dirty.get(agent_id) != "replan":
            self._dirty[agent_id] = what

    def set_tasks(self, tasks: Iterable[Task]) -> None:
        """Make ``tasks`` the task set: others are removed, new ones added, rewards updated."""
        tasks = _unique(tasks)
        new_ids = {t.task_id for t in tasks}
        gone = [j for j in self.tasks if j not in new_ids]
        if gone:
            self.remove_tasks(gone)
        fresh = [t for t in tasks if t.task_id not in self.tasks]
        moved = [t for t in tasks if t.task_id in self.tasks and (t.x_m, t.y_m) != (
            self.tasks[t.task_id].x_m, self.tasks[t.task_id].y_m)]
        if moved:
            self.remove_tasks([t.task_id for t in moved])
            fresh += moved
        changed = {
            t.task_id: t.reward
            for t in tasks
            if t.task_id in self.tasks and t.reward != self.tasks[t.task_id].reward
        }
        if fresh:
            self.add_tasks(fresh)
        if changed:
            self.update_rewards(changed)

    def add_tasks(self, tasks: Iterable[Task]) -> None:
        """New tasks; every agent reconsiders its bundle (a new task may beat a held one)."""
        tasks = _unique(tasks)
        dup = [t.task_id for t in tasks if t.task_id in self.tasks]
        if dup:
            raise InputError(f"add_tasks: task id(s) {dup} already exist; use update_rewards")
        if not tasks:
            return
        for t in tasks:
            self.tasks[t.task_id] = t
        for agent_id, agent in self.agents.items():
            agent.add_tasks(tasks)
            self._mark(agent_id, "replan")

    def remove_tasks(self, task_ids: Iterable[int]) -> None:
        """Tasks done or withdrawn; agents that held one replan, the others just forget them."""
        ids = [int(j) for j in task_ids]
        unknown = [j for j in ids if j not in self.tasks]
        if unknown:
            raise InputError(f"remove_tasks: unknown task id(s) {unknown}")
        for j in ids:
            del self.tasks[j]
        for agent_id, agent in self.agents.items():
            # a run cut short (time or message limit) can leave an agent's broadcast pending;
            # its registers are held as task indices, which the removal renumbers: carry them
            # over by task id (the removed ones are forgotten by everyone, so they are dropped)
            box = self._pending.get(agent_id)
            held = [int(agent.ids[j]) for j in box] if box else []
            if agent.remove_tasks(ids):
                self._mark(agent_id, "replan")
            else:
                self._mark(agent_id, "build")
            if box:
                self._pending[agent_id] = {agent.index[t]: None for t in held if t in agent.index}

    def update_rewards(self, rewards: Mapping[int, float]) -> None:
        """New rewards ``{task_id: reward}``; every agent re-bids (scores changed)."""
        unknown = [j for j in rewards if int(j) not in self.tasks]
        if unknown:
            raise InputError(f"update_rewards: unknown task id(s) {unknown}")
        for j, reward in rewards.items():
            old = self.tasks[int(j)]
            self.tasks[int(j)] = Task(old.task_id, old.x_m, old.y_m, float(reward))
        for agent_id, agent in self.agents.items():
            agent.set_rewards(rewards)
            self._mark(agent_id, "replan")

    def set_goals(self, goals: Mapping[int, int | None], margin: float) -> None:
        """Goal hysteresis: each agent's current goal (``{agent_id: task_id or None}``; agents
        left out have none) and the relative ``margin`` by which a new bundle must beat
        keeping it (:meth:`Agent.set_goal`).  An agent whose goal changed replans."""
        check_positive("margin", margin, allow_zero=True)
        for agent_id, agent in self.agents.items():
            if agent.set_goal(goals.get(agent_id), margin):
                self._mark(agent_id, "replan")

    def set_positions(self, positions: Mapping[int, tuple[float, float]]) -> None:
        """Agents moved; each moved agent re-bids its path from the new position."""
        for agent_id, pos in positions.items():
            agent = self._agent(agent_id, "set_positions")
            xy = np.asarray(pos, dtype=float)
            if xy.shape != (2,) or not np.all(np.isfinite(xy)):
                raise InputError(f"set_positions: agent {agent_id} position {pos!r} is not (x, y)")
            if not np.array_equal(xy, agent.position):
                agent.set_position((float(xy[0]), float(xy[1])))
                self._mark(int(agent_id), "replan")

    def add_agent(self, agent_id: int, position: tuple[float, float]) -> None:
        """A new agent joins; its neighbours send it their state when the next run starts."""
        agent_id = int(agent_id)
        self._new_agent(agent_id, position)
        for other_id, other in self.agents.items():
            other.departed.discard(agent_id)
            if other_id != agent_id:
                self._send_state.add(other_id)

    def remove_agent(self, agent_id: int) -> None:
        """An agent drops out (the others are told, as a heartbeat timeout would); its tasks
        become free and everyone replans so they are taken up."""
        self._agent(agent_id, "remove_agent")
        del self.agents[int(agent_id)]
        self._dirty.pop(int(agent_id), None)
        self._pending.pop(int(agent_id), None)  # its pending broadcast is never sent
        self._send_state.discard(int(agent_id))
        self._reach = {}
        for other_id, other in self.agents.items():
            other.forget_agent(int(agent_id), self.time_s)
            self._mark(other_id, "replan")

    def _agent(self, agent_id: int, where: str) -> Agent:
        agent = self.agents.get(int(agent_id))
        if agent is None:
            raise InputError(f"{where}: unknown agent {agent_id}; agents: {sorted(self.agents)}")
        return agent

    # ------------------------------------------------------------------ simulation
    def _positions(self) -> dict[int, np.ndarray]:
        return {a: agent.position for a, agent in self.agents.items()}

    def _broadcast(self, sender: int, msg: Message, counters: dict[str, int]) -> None:
        """Send ``msg`` to every agent the network relays it to (one copy each)."""
        reach = self._reach.get(sender)
        if reach is None:
            reach = self._reach[sender] = self.network.reach(
                sender, sorted(self.agents), self._positions()
            )
        receivers, hops = reach
        counters["broadcasts"] += 1
        if not receivers:
            return
        delays, arrives = self.network.transmit(len(receivers), hops)
        counters["messages"] += len(receivers)
        if self.record_trace:
            for receiver, ok in zip(receivers, arrives.tolist()):
                self._trace.append((self.time_s, sender, receiver, bool(ok), len(msg)))
        counters["lost"] += int(len(receivers) - np.count_nonzero(arrives))
        # copies due at the same instant travel as one event, in receiver order (the order
        # separate events with consecutive sequence numbers would have)
        batches: dict[float, list[int]] = {}
        for receiver, delay, ok in zip(receivers, delays.tolist(), arrives.tolist()):
            if ok:
                batches.setdefault(delay, []).append(receiver)
        for delay, group in batches.items():
            heapq.heappush(self._events, (self.time_s + delay, next(self._seq), _DELIVER, (group, msg)))
            if msg.kind != "state":  # quiet may fall with periodic rebroadcasts in flight
                self._in_flight += len(group)

    def _update_reach(self) -> None:
        """Tell every agent who is out of its reach now (positions are fixed during a run).
        An agent whose view of the winners changed replans; one that has teammates back in
        reach sends them its whole state, as on a join, so news from the time apart is
        exchanged without waiting for a periodic rebroadcast."""
        ids = sorted(self.agents)
        for group in self.network.components(ids, self._positions()):
            members = set(group)
            away = [a for a in ids if a not in members]
            for agent_id in group:
                agent = self.agents[agent_id]
                before = agent.out_of_reach
                if agent.set_out_of_reach(away):
                    self._mark(agent_id, "replan")
                if before - agent.out_of_reach:
                    self._send_state.add(agent_id)

    def run(self, max_time_s: float = 60.0, max_messages: int = 10_000_000) -> Allocation:
        """Run the asynchronous protocol until the network is quiet (or a limit is hit)."""
        check_positive("max_time_s", max_time_s)
        check_int("max_messages", max_messages, 1)
        self._trace = []
        counters = {"broadcasts": 0, "messages": 0, "lost": 0}
        t0 = self.time_s
        t_end = t0 + max_time_s
        self._reach = {}
        net = self.network_config
        if net.range_m is not None or net.topology != "all":
            self._update_reach()
        # agents act on what changed since the last run, in id order (deterministic)
        for agent_id in sorted(self._send_state):
            agent = self.agents[agent_id]
            self._broadcast(agent_id, agent.state_message(self.time_s), counters)
        self._send_state.clear()
        for agent_id in sorted(self._dirty):
            agent = self.agents[agent_id]
            if self._dirty[agent_id] == "replan":
                changed = agent.replan(self.time_s)
            else:
                changed = agent.build_bundle(self.time_s)
            if changed:
                msg = agent.message(agent.own_registers(changed), self.time_s)
                self._broadcast(agent_id, msg, counters)
        self._dirty.clear()
        # periodic full-state rebroadcasts, staggered over one period
        self._events = [e for e in self._events if e[2] != _HEARTBEAT]
        heapq.heapify(self._events)
        period = self.rebroadcast_period_s
        if period > 0:
            ids = sorted(self.agents)
            for rank, agent_id in enumerate(ids):
                when = self.time_s + period * (rank + 1) / len(ids)
                heapq.heappush(self._events, (when, next(self._seq), _HEARTBEAT, agent_id))
        last_activity = self.time_s
        converged = False
        while self._events:
            if counters["messages"] >= max_messages:
                break
            when, _, kind, payload = self._events[0]
            if when > t_end:
                break
            heapq.heappop(self._events)
            self.time_s = when
            if kind == _DELIVER:
                receivers, msg = payload  # type: ignore[misc]
                if msg.kind != "state":
                    self._in_flight -= len(receivers)
                if msg.sender not in self.agents:
                    continue  # copies from an agent that has left
                for receiver in receivers:
                    agent = self.agents.get(receiver)
                    if agent is None:
                        continue
                    if not agent.merge(msg):
                        continue
                    last_activity = when
                    box = self._pending.get(receiver)
                    if box is None:
                        # the flush sorts after every copy already due now (they have lower
                        # sequence numbers), and the flushes of one instant in the order the
                        # agents first took news: one broadcast per agent per instant
                        self._pending[receiver] = box = {}
                        heapq.heappush(self._events, (when, next(self._seq), _FLUSH, receiver))
                        self._in_flight += 1
                    box.update(dict.fromkeys(agent.repair(when)))
            elif kind == _FLUSH:
                self._in_flight -= 1
                agent_id = payload  # type: ignore[assignment]
                box = self._pending.pop(agent_id, None)
                agent = self.agents.get(agent_id)
                if agent is None or not box:
                    continue  # gone, or took news but rewrote none of its own registers
                msg = agent.message(agent.own_registers(box), when)
                self._broadcast(agent_id, msg, counters)
            else:
                agent_id = payload  # type: ignore[assignment]
                if agent_id not in self.agents:
                    continue
                if (
                    self._in_flight == 0
                    and when - last_activity >= self.quiet_time_s
                    and self.consistent()
                ):
                    converged = True
                    break
                self._broadcast(agent_id, self.agents[agent_id].state_message(when), counters)
                heapq.heappush(self._events, (when + period, next(self._seq), _HEARTBEAT, agent_id))
        else:
            converged = self.consistent()
        if not converged and self._in_flight == 0 and period <= 0:
            converged = self.consistent()
        self._events = [e for e in self._events if e[2] != _HEARTBEAT]
        heapq.heapify(self._events)
        return self._allocation(converged, counters, self.time_s - t0)

    # ------------------------------------------------------------------ read-outs
    def consistent(self) -> bool:
        """Every connected group agrees on all winners and every agent holds what it wins."""
        ids = sorted(self.agents)
        for group in self.network.components(ids, self._positions()):
            first = self.agents[group[0]]
            for agent_id in group:
                agent = self.agents[agent_id]
                if not np.array_equal(agent.z, first.z):
                    return False
                mine = np.flatnonzero(agent.z == agent_id)
                if sorted(mine.tolist()) != sorted(agent.bundle):
                    return False
        return True

    def _allocation(self, converged: bool, counters: dict[str, int], elapsed: float) -> Allocation:
        paths, winners, bids, scores = {}, {}, {}, {}
        for agent_id in sorted(self.agents):
            agent = self.agents[agent_id]
            paths[agent_id] = agent.path_ids()
            scores[agent_id] = agent.path_score()
            for j in agent.bundle:
                task_id, bid = int(agent.ids[j]), float(agent.y[j])
                if task_id not in winners or bid > bids[task_id]:
                    winners[task_id], bids[task_id] = agent_id, bid
        return Allocation(
            paths=paths,
            winners=winners,
            bids=bids,
            scores=scores,
            converged=converged,
            n_messages=counters["messages"],
            n_broadcasts=counters["broadcasts"],
            n_lost=counters["lost"],
            sim_time_s=elapsed,
            trace=list(self._trace) if self.record_trace else None,
        )

    def agent_views(self) -> dict[int, dict[int, int]]:
        """Each agent's belief ``{task_id: winner}`` (winner ``-1``: none), for inspection."""
        return {
            a: dict(zip(agent.ids.tolist(), agent.z.tolist())) for a, agent in self.agents.items()
        }


def _unique(tasks: Iterable[Task]) -> list[Task]:
    tasks = list(tasks)
    seen: set[int] = set()
    for t in tasks:
        if not isinstance(t, Task):
            raise InputError(f"expected Task, got {type(t).__name__}")
        if t.task_id in seen:
            raise InputError(f"task id {t.task_id} appears twice")
        seen.add(t.task_id)
    return tasks

