"""A simulated broadcast network: latency, jitter (hence reordering), loss and topology.

Agents talk only through :class:`Message` values.  :class:`Network` decides who hears a
broadcast and when each copy arrives.  The links are the topology, optionally cut by a
communication range; a broadcast is relayed hop by hop through teammates, so it reaches every
agent joined to the sender by a chain of links (its connected group, :meth:`Network.reach`),
after ``latency_s`` per hop plus one uniform draw in ``[0, latency_jitter_s)`` (so copies
overtake each other when the jitter exceeds the gap between sends).  Each copy is dropped
independently with ``loss_prob`` (end to end).  Every draw comes from the
``numpy.random.Generator`` passed in, in event order,
so one seed gives one message trace.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping

import numpy as np

from genexplore.core.config import check_positive, check_range
from genexplore.core.errors import InputError

__all__ = ["Message", "Network", "NetworkConfig"]


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """``topology``: ``"all"`` (everyone hears everyone), ``"line"`` (agents in increasing id
    order, each hears its two neighbours) or an adjacency mapping ``{agent_id: [neighbour ids]}``
    (links are made symmetric).  ``range_m``: if set, a link also needs the two agents within
    this distance (positions as last set).  Messages are relayed along links, ``latency_s``
    per hop."""

    latency_s: float = 0.01
    latency_jitter_s: float = 0.0
    loss_prob: float = 0.0
    topology: str | Mapping[int, Iterable[int]] = "all"
    range_m: float | None = None

    def __post_init__(self) -> None:
        check_positive("latency_s", self.latency_s, allow_zero=True)
        check_positive("latency_jitter_s", self.latency_jitter_s, allow_zero=True)
        check_range("loss_prob", self.loss_prob, 0.0, 0.99)
        if isinstance(self.topology, str):
            if self.topology not in ("all", "line"):
                raise InputError(
                    f"unknown topology {self.topology!r}; allowed: all, line, or an adjacency "
                    "mapping {agent_id: [neighbour ids]}"
                )
        elif isinstance(self.topology, Mapping):
            frozen = {}
            for node, nbrs in self.topology.items():
                nbrs = tuple(int(n) for n in nbrs)
                if int(node) in nbrs:
                    raise InputError(f"topology: agent {node} lists itself as a neighbour")
                frozen[int(node)] = nbrs
            object.__setattr__(self, "topology", frozen)
        else:
            raise InputError(
                f"topology must be 'all', 'line' or a mapping, got {type(self.topology).__name__}"
            )
        if self.range_m is not None:
            check_positive("range_m", self.range_m)


class Message:
    """One broadcast: some of the bid registers the sender knows, as parallel arrays.

    Each entry is one register: ``task_ids``, ``bids`` (0: none or withdrawn), ``winners`` (the
    agent whose bid it is, the only one that ever writes it) and ``stamps`` (seconds on that
    agent's clock when it wrote the bid).  The arrays are fresh copies taken when the
    message is built and never mutated afterwards, so all copies in flight share them.
    """

    __slots__ = ("sender", "sent_s", "task_ids", "bids", "winners", "stamps", "kind")

    def __init__(
        self,
        sender: int,
        sent_s: float,
        task_ids: np.ndarray,
        bids: np.ndarray,
        winners: np.ndarray,
        stamps: np.ndarray,
        kind: str = "update",
    ) -> None:
        self.sender = sender
        self.sent_s = sent_s
        self.task_ids = task_ids
        self.bids = bids
        self.winners = winners
        self.stamps = stamps
        self.kind = kind

    def __len__(self) -> int:
        return len(self.task_ids)

    def __repr__(self) -> str:
        return f"Message({self.kind} from {self.sender} at {self.sent_s:.4f} s, {len(self)} tasks)"


class Network:
    """Who hears a broadcast, when, and which copies are lost."""

    def __init__(self, config: NetworkConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng

    def neighbours(
        self, sender: int, agent_ids: list[int], positions: Mapping[int, np.ndarray]
    ) -> list[int]:
        """Agents that hear ``sender`` now (``agent_ids`` sorted, live agents only)."""
        topo = self.config.topology
        if topo == "all":
            out = [a for a in agent_ids if a != sender]
        elif topo == "line":
            k = agent_ids.index(sender)
            out = agent_ids[max(k - 1, 0) : k] + agent_ids[k + 1 : k + 2]
        else:
            linked = set(topo.get(sender, ()))  # type: ignore[union-attr]
            linked.update(a for a, nbrs in topo.items() if sender in nbrs)  # type: ignore[union-attr]
            out = [a for a in agent_ids if a in linked]
        if self.config.range_m is not None:
            here = positions[sender]
            r2 = self.config.range_m**2
            out = [a for a in out if float(np.sum((positions[a] - here) ** 2)) <= r2]
        return out

    def reach(
        self, sender: int, agent_ids: list[int], positions: Mapping[int, np.ndarray]
    ) -> tuple[list[int], list[int]]:
        """Agents a broadcast of ``sender`` reaches, relayed through teammates along the links
        (``agent_ids`` order), and the number of hops to each (breadth first: the shortest
        chain of links)."""
        if self.config.topology == "all" and self.config.range_m is None:
            others = [a for a in agent_ids if a != sender]
            return others, [1] * len(others)
        hops = {sender: 0}
        frontier = [sender]
        while frontier:
            nxt = []
            for node in frontier:
                for nb in self.neighbours(node, agent_ids, positions):
                    if nb not in hops:
                        hops[nb] = hops[node] + 1
                        nxt.append(nb)
            frontier = nxt
        out = [a for a in agent_ids if a in hops and a != sender]
        return out, [hops[a] for a in out]

    def transmit(
        self, n_receivers: int, hops: list[int] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Delays (s) of ``n_receivers`` copies, relayed over ``hops[k]`` links each (default
        one), and whether each one arrives."""
        cfg = self.config
        if hops is None:
            delays = np.full(n_receivers, cfg.latency_s)
        else:
            delays = np.asarray(hops, dtype=float) * cfg.latency_s
        if cfg.latency_jitter_s > 0:
            delays += self.rng.uniform(0.0, cfg.latency_jitter_s, n_receivers)
        if cfg.loss_prob > 0:
            arrives = self.rng.random(n_receivers) >= cfg.loss_prob
        else:
            arrives = np.ones(n_receivers, dtype=bool)
        return delays, arrives

    def components(
        self, agent_ids: list[int], positions: Mapping[int, np.ndarray]
    ) -> list[list[int]]:
        """Connected groups of agents under the current topology and range."""
        seen: set[int] = set()
        groups = []
        for a in agent_ids:
            if a in seen:
                continue
            group = sorted([a, *self.reach(a, agent_ids, positions)[0]])
            seen.update(group)
            groups.append(group)
        return groups
