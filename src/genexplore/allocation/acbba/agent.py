"""One ACBBA agent: its own bundle and path, and what it knows of every agent's bid on every task.

Knowledge is kept as *bid registers*: for each (agent ``k``, task ``j``) the bid ``k`` last
placed on ``j`` (``0``: none or withdrawn) and the stamp ``k``'s clock gave that write.  Only
``k`` ever writes its registers; everyone else merges what arrives by keeping, per register,
the copy with the later stamp (:meth:`Agent.receive`).  Stamps are therefore only ever compared
with stamps from the same clock, and stale copies (however they are delayed, reordered or
relayed) can never overwrite newer news nor come back to life.  The winner ``z[j]`` and winning
bid ``y[j]`` an agent believes in are derived: the highest bid among the registers of ``j``
(ties to the lower agent id), ``t[j]`` the stamp of that bid.  After a message the agent
releases the first task of its bundle it no longer wins *and every task added after it* (their
bids were computed on a path that no longer exists), withdraws those bids, then grows the
bundle again greedily.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from genexplore.allocation.acbba.network import Message
from genexplore.allocation.acbba.scoring import ACBBAConfig, Task, TravelCache, TravelTime, insertion_gains

__all__ = ["Agent", "NONE"]

NONE = -1
_NO_ID = np.iinfo(np.int64).max  # owner of a spare register row
_INITIAL_ROWS = 4  # register rows allocated up front (doubled when more agents are heard of)
_FEW = 32  # messages up to this many entries are merged entry by entry (cheaper than numpy)


class Agent:
    """An ACBBA agent.  It shares nothing with other agents but :class:`Message` values.

    ``bids[r, j]`` / ``stamps[r, j]``: the register of agent ``owners[r]`` for task ``j``
    (row 0 is this agent's own); rows are added as agents are heard of.
    """

    def __init__(
        self,
        agent_id: int,
        position_xy: tuple[float, float],
        config: ACBBAConfig,
        travel_time: TravelTime,
    ) -> None:
        self.agent_id = int(agent_id)
        self.config = config
        self.position = np.asarray(position_xy, dtype=float).reshape(2)
        self._log_discount = math.log(config.discount)
        self.cache = TravelCache(self.agent_id, travel_time)
        self.ids = np.empty(0, dtype=np.int64)
        self.xy = np.empty((0, 2))
        self.rewards = np.empty(0)
        self.owners = np.full(_INITIAL_ROWS, _NO_ID, dtype=np.int64)
        self.owners[0] = self.agent_id
        self.row: dict[int, int] = {self.agent_id: 0}
        self.bids = np.zeros((_INITIAL_ROWS, 0))
        self.stamps = np.full((_INITIAL_ROWS, 0), -np.inf)
        self.y = np.empty(0)
        self.z = np.empty(0, dtype=np.int64)
        self.t = np.empty(0)
        self.index: dict[int, int] = {}
        self.bundle: list[int] = []  # task indices in the order they were won
        self.gains: list[float] = []  # marginal score of each bundle task when it was added
        self.path: list[int] = []  # the same tasks in driving order
        self.departed: set[int] = set()
        # False for the register rows of agents out of reach (no chain of links to them now):
        # their bids are kept, so they count again on reconnection, but win nothing meanwhile
        self.live = np.ones(_INITIAL_ROWS, dtype=bool)
        self.out_of_reach: set[int] = set()
        self._lookup: tuple[np.ndarray, np.ndarray] | None = None  # sorted task ids, columns
        self._gains_memo: tuple | None = None  # see _insertion_gains
        self._last_stamp = -np.inf
        # goal hysteresis (Team.set_goals): the task this agent's robot drives to now and the
        # relative bonus its reward gets in this agent's own scoring
        self.goal_id: int | None = None
        self.goal_margin = 0.0

    def stamp(self, now: float) -> float:
        """A timestamp from this agent's clock, strictly later than any it gave before, so
        every write to one of its registers supersedes the previous one even within one
        instant."""
        t = now if now > self._last_stamp else float(np.nextafter(self._last_stamp, np.inf))
        self._last_stamp = t
        return t

    # ------------------------------------------------------------------ registers
    def reserve_rows(self, n_agents: int) -> None:
        """Room for the registers of ``n_agents`` agents (this one included), so a team of
        known size does not grow the register arrays one doubling at a time."""
        extra = n_agents - len(self.owners)
        if extra > 0:
            n = len(self.ids)
            self.owners = np.concatenate([self.owners, np.full(extra, _NO_ID, dtype=np.int64)])
            self.live = np.concatenate([self.live, np.ones(extra, dtype=bool)])
            self.bids = np.vstack([self.bids, np.zeros((extra, n))])
            self.stamps = np.vstack([self.stamps, np.full((extra, n), -np.inf)])

    def _owner_row(self, agent_id: int) -> int:
        """The register row of ``agent_id``, added when first heard of.  Rows grow by
        doubling; spare rows hold no bid and never win."""
        r = self.row.get(agent_id)
        if r is None:
            r = len(self.row)
            if r == len(self.owners):
                self.reserve_rows(2 * r)
            self.row[agent_id] = r
            self.owners[r] = agent_id
            self.live[r] = agent_id not in self.out_of_reach
        return r

    def _write_own(self, j: int, bid: float, now: float) -> None:
        self.bids[0, j] = bid
        self.stamps[0, j] = self.stamp(now)

    def _derive(self, cols: list[int] | np.ndarray) -> None:
        """Winner, winning bid and its stamp of tasks ``cols`` recomputed from their registers
        (nobody bidding: winner ``NONE``, bid 0; agents out of reach bid nothing)."""
        cols = np.asarray(cols, dtype=np.intp)
        if cols.size == 0:
            return
        b = self.bids[:, cols]
        if not self.live.all():
            b = np.where(self.live[:, None], b, 0.0)
        best = b.max(axis=0)
        win_row = np.where(b == best, self.owners[:, None], _NO_ID).argmin(axis=0)
        self.y[cols] = best  # bids are >= 0; 0 means nobody bids
        self.z[cols] = np.where(best > 0, self.owners[win_row], NONE)
        self.t[cols] = self.stamps[win_row, cols]

    # ------------------------------------------------------------------ task set
    def add_tasks(self, tasks: Iterable[Task]) -> None:
        tasks = list(tasks)
        if not tasks:
            return
        n = len(tasks)
        base = len(self.ids)
        for k, task in enumerate(tasks):
            self.index[int(task.task_id)] = base + k
        new_xy = np.array([[t.x_m, t.y_m] for t in tasks], dtype=float)
        self.ids = np.concatenate([self.ids, np.array([t.task_id for t in tasks], dtype=np.int64)])
        self.xy = np.concatenate([self.xy, new_xy])
        self.rewards = np.concatenate([self.rewards, [float(t.reward) for t in tasks]])
        rows = len(self.owners)
        self.bids = np.hstack([self.bids, np.zeros((rows, n))])
        self.stamps = np.hstack([self.stamps, np.full((rows, n), -np.inf)])
        self.y = np.concatenate([self.y, np.zeros(n)])
        self.z = np.concatenate([self.z, np.full(n, NONE, dtype=np.int64)])
        self.t = np.concatenate([self.t, np.full(n, -np.inf)])
        self.cache.extend(new_xy)
        self._lookup = None
        self._gains_memo = None

    def remove_tasks(self, task_ids: Iterable[int]) -> bool:
        """Forget tasks; returns whether the bundle lost one (then the agent must replan)."""
        gone = [self.index[int(j)] for j in task_ids if int(j) in self.index]
        if not gone:
            return False
        keep = np.ones(len(self.ids), dtype=bool)
        keep[gone] = False
        hit = any(not keep[j] for j in self.bundle)
        remap = np.cumsum(keep) - 1
        self.cache.delete(keep, [int(self.ids[j]) for j in gone])
        self.gains = [g for j, g in zip(self.bundle, self.gains) if keep[j]]
        self.bundle = [int(remap[j]) for j in self.bundle if keep[j]]
        self.path = [int(remap[j]) for j in self.path if keep[j]]
        self.ids, self.xy, self.rewards = self.ids[keep], self.xy[keep], self.rewards[keep]
        self.bids, self.stamps = self.bids[:, keep], self.stamps[:, keep]
        self.y, self.z, self.t = self.y[keep], self.z[keep], self.t[keep]
        self.index = {int(j): n for n, j in enumerate(self.ids)}
        self._lookup = None
        self._gains_memo = None
        return hit

    def set_goal(self, task_id: int | None, margin: float) -> bool:
        """The robot's current goal (None: none) and the hysteresis ``margin``: this agent
        scores its current goal at ``(1 + margin)`` times its reward, so a bundle without it
        wins only when it beats keeping the goal by ``margin`` times the goal's discounted
        reward (and a teammate takes the goal over only by outbidding the bonus).  Returns
        whether anything changed (then the agent must replan)."""
        task_id = None if task_id is None else int(task_id)
        if task_id == self.goal_id and float(margin) == self.goal_margin:
            return False
        self.goal_id, self.goal_margin = task_id, float(margin)
        self._gains_memo = None
        return True

    def scoring_rewards(self) -> np.ndarray:
        """The rewards this agent scores paths with: its task rewards, the current goal's
        raised by the hysteresis margin (:meth:`set_goal`)."""
        j = self.index.get(self.goal_id) if self.goal_id is not None and self.goal_margin > 0 else None
        if j is None:
            return self.rewards
        out = self.rewards.copy()
        out[j] *= 1.0 + self.goal_margin
        return out

    def set_rewards(self, rewards: Mapping[int, float]) -> None:
        for task_id, reward in rewards.items():
            self.rewards[self.index[int(task_id)]] = float(reward)
        self._gains_memo = None

    def set_position(self, xy: tuple[float, float]) -> None:
        self.position = np.asarray(xy, dtype=float).reshape(2)
        self.cache.drop("start")

    def forget_agent(self, agent_id: int, now: float) -> list[int]:
        """``agent_id`` left the team: its bids no longer count (its registers read 0 and
        copies still arriving by relay are ignored).  Returns the tasks it was winning."""
        self.departed.add(int(agent_id))
        held = np.flatnonzero(self.z == agent_id)
        r = self.row.get(int(agent_id))
        if r is not None:
            self.bids[r] = 0.0
            self._derive(held)
        return held.tolist()

    # ------------------------------------------------------------------ planning
    def _rows(self) -> tuple[np.ndarray, list[np.ndarray]]:
        start = self.cache.row("start", self.position, self.xy)
        rows = [self.cache.row(int(self.ids[j]), self.xy[j], self.xy) for j in self.path]
        return start, rows

    def build_bundle(self, now: float) -> list[int]:
        """Greedily add the task of best marginal score (that outbids its known winner) at its
        best place in the path, until the bundle is full or nothing is worth bidding on.
        Bids never rise along the bundle (a bid is capped by the previous one): the
        diminishing-marginal-gain condition the consensus needs to converge, enforced
        whatever the travel times.  Returns the task indices bid on."""
        added: list[int] = []
        size = self.config.bundle_size
        if len(self.bundle) >= size or len(self.ids) == 0:
            return added
        me = self.agent_id
        start, rows = self._rows()
        cap = self.y[self.bundle[-1]] if self.bundle else np.inf
        while len(self.bundle) < size:
            gains, where = self._insertion_gains(start, rows)
            bids = np.minimum(gains, cap)
            ok = (bids > 0) & ((bids > self.y) | ((bids == self.y) & (me < self.z)))
            if not ok.any():
                break
            j = int(np.argmax(np.where(ok, gains, -np.inf)))
            bid = float(bids[j])
            pos = int(where[j])
            self.path.insert(pos, j)
            rows.insert(pos, self.cache.row(int(self.ids[j]), self.xy[j], self.xy))
            self.bundle.append(j)
            self.gains.append(float(gains[j]))
            self._write_own(j, bid, now)
            self.y[j], self.z[j], self.t[j] = bid, me, self.stamps[0, j]
            cap = bid
            added.append(j)
        return added

    def _insertion_gains(self, start: np.ndarray, rows: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """:func:`insertion_gains` of the current path, remembered while the path, its travel
        rows, the rewards and the task set stay the same: they depend on nothing else (not
        on the others' bids), and after most messages the bundle is rebuilt on an unchanged
        path."""
        memo = self._gains_memo
        if (
            memo is not None
            and memo[0] == self.path
            and memo[1] is start
            and len(memo[2]) == len(rows)
            and all(a is b for a, b in zip(memo[2], rows))
        ):
            return memo[3], memo[4]
        gains, where = insertion_gains(start, rows, self.path, self.scoring_rewards(), self._log_discount)
        gains.flags.writeable = False
        where.flags.writeable = False
        self._gains_memo = (list(self.path), start, list(rows), gains, where)
        return gains, where

    def replan(self, now: float) -> list[int]:
        """Release the whole bundle and build it again (after a move or a change of rewards)."""
        released = self._release_from(0, now)
        return _merge(released, self.build_bundle(now))

    def _release_from(self, n: int, now: float) -> list[int]:
        """Drop bundle positions ``n`` onwards and withdraw their bids (register 0, stamped
        now), so a bid made for a path that no longer exists never counts again."""
        if n >= len(self.bundle):
            return []
        dropped = self.bundle[n:]
        del self.bundle[n:]
        del self.gains[n:]
        gone = set(dropped)
        self.path = [j for j in self.path if j not in gone]
        for j in dropped:
            self._write_own(j, 0.0, now)
        self._derive(dropped)
        return dropped

    # ------------------------------------------------------------------ consensus
    def _columns(self, task_ids: np.ndarray) -> np.ndarray:
        """Column of each task id (``-1``: a task this agent does not know)."""
        if self._lookup is None:
            order = np.argsort(self.ids, kind="stable")
            self._lookup = (self.ids[order], order)
        keys, order = self._lookup
        if len(keys) == 0:
            return np.full(len(task_ids), -1, dtype=np.intp)
        at = np.minimum(np.searchsorted(keys, task_ids), len(keys) - 1)
        return np.where(keys[at] == task_ids, order[at], -1)

    def merge(self, msg: Message) -> list[tuple[int, int]]:
        """Take every register ``msg`` carries whose stamp is later than the one held (by more
        than ``time_eps_s``), skipping unknown tasks, this agent's own registers and departed
        agents' bids, and bring the winners of the tasks touched up to date.  Returns the
        registers taken, ``(task index, owner row)``, in message order.  A short message (an
        update: a few registers) is merged entry by entry, a long one (a full-state message
        carries every register its sender knows) in one vectorised pass; both give the same
        registers and winners."""
        if len(msg) <= _FEW:
            return self._merge_few(msg)
        return self._merge_many(msg)

    def _merge_many(self, msg: Message) -> list[tuple[int, int]]:
        """:meth:`merge`, vectorised (a message holds each register at most once, so the
        writes never collide)."""
        cols = self._columns(msg.task_ids)
        owners, bids, stamps = msg.winners, msg.bids, msg.stamps
        keep = (cols >= 0) & (owners != self.agent_id)
        if self.departed:
            keep &= ~np.isin(owners, list(self.departed))
        if not keep.all():
            if not keep.any():
                return []
            cols, owners, bids, stamps = cols[keep], owners[keep], bids[keep], stamps[keep]
        heard, inverse = np.unique(owners, return_inverse=True)
        rows = np.array([self._owner_row(o) for o in heard.tolist()], dtype=np.intp)[inverse]
        newer = stamps > self.stamps[rows, cols] + self.config.time_eps_s
        if not newer.all():
            if not newer.any():
                return []
            cols, rows, bids, stamps = cols[newer], rows[newer], bids[newer], stamps[newer]
        self.bids[rows, cols] = bids
        self.stamps[rows, cols] = stamps
        self._derive(np.unique(cols))
        return list(zip(cols.tolist(), rows.tolist()))

    def _merge_few(self, msg: Message) -> list[tuple[int, int]]:
        """:meth:`merge` of one short message, entry by entry (a message holds each register
        at most once)."""
        me, eps = self.agent_id, self.config.time_eps_s
        index, row, departed, live = self.index, self.row, self.departed, self.live
        y, z, t = self.y, self.z, self.t
        out: list[tuple[int, int]] = []
        redo: dict[int, None] = {}
        for task_id, bid, owner, stamp in zip(
            msg.task_ids.tolist(), msg.bids.tolist(), msg.winners.tolist(), msg.stamps.tolist()
        ):
            j = index.get(task_id)
            if j is None or owner == me or owner in departed:
                continue  # unknown or removed task; my own register; a departed agent's bid
            r = row.get(owner)
            if r is None:
                r = self._owner_row(owner)
                live = self.live
            if stamp > self.stamps[r, j] + eps:
                self.bids[r, j] = bid
                self.stamps[r, j] = stamp
                out.append((j, r))
                if not live[r]:
                    continue  # out of reach: kept, but it wins nothing
                yj, zj = y[j], z[j]
                if bid > yj or (bid == yj and bid > 0 and owner < zj):
                    y[j], z[j], t[j] = bid, owner, stamp  # the new best bid
                elif owner == zj:
                    redo[j] = None  # the winner lowered or withdrew its bid
        if redo:
            self._derive(list(redo))
        return out

    def repair(self, now: float) -> list[int]:
        """Release the first bundle task this agent no longer wins and every task after it,
        then grow the bundle again.  Returns the task indices whose own register changed."""
        me = self.agent_id
        lost = next((n for n, j in enumerate(self.bundle) if self.z[j] != me), None)
        released = self._release_from(lost, now) if lost is not None else []
        return _merge(released, self.build_bundle(now))

    def receive(self, msg: Message, now: float) -> list[tuple[int, int]]:
        """Merge the registers a message carries (:meth:`merge`), repair the bundle
        (:meth:`repair`), and return the registers ``(task index, owner row)`` that changed
        (empty: nothing new): those taken from the message, then this agent's own."""
        taken = self.merge(msg)
        if not taken:
            return []
        out = dict.fromkeys(taken)
        for j in self.repair(now):
            out[(j, 0)] = None
        return list(out)

    def set_out_of_reach(self, agent_ids: Iterable[int]) -> bool:
        """Agents ``agent_ids`` cannot be reached now (no chain of links to them): their bids
        are kept, so they count again once back in reach, but win nothing meanwhile, as a
        heartbeat timeout would decide; so a team that splits re-allocates among each part
        what the other part held.  Returns whether that changed any winner (then the agent
        must replan)."""
        away = set(int(a) for a in agent_ids) - {self.agent_id}
        if away == self.out_of_reach:
            return False
        self.out_of_reach = away
        self.live = np.array([o not in away for o in self.owners.tolist()], dtype=bool)
        z = self.z.copy()
        self._derive(np.arange(len(self.ids)))
        return not np.array_equal(z, self.z)

    def message(
        self, registers: list[tuple[int, int]], now: float, kind: str = "update"
    ) -> Message:
        """A message carrying ``registers`` ``(task index, owner row)``: per entry the task
        id, the bid, the agent whose bid it is (``winners``) and that agent's stamp."""
        reg = np.asarray(registers, dtype=np.intp).reshape(-1, 2)
        cols, rows = reg[:, 0], reg[:, 1]
        return Message(
            self.agent_id,
            now,
            self.ids[cols],
            self.bids[rows, cols],
            self.owners[rows],
            self.stamps[rows, cols],
            kind,
        )

    def own_registers(self, idx: Iterable[int]) -> list[tuple[int, int]]:
        """This agent's registers of tasks ``idx`` (what a planning step wrote)."""
        return [(int(j), 0) for j in idx]

    def state_message(self, now: float) -> Message:
        """Every register this agent has heard of (periodic rebroadcast, join hand-shake)."""
        rows, cols = np.nonzero(self.stamps > -np.inf)
        live = ~np.isin(self.owners[rows], list(self.departed))
        return self.message(list(zip(cols[live].tolist(), rows[live].tolist())), now, kind="state")

    # ------------------------------------------------------------------ read-outs
    def path_ids(self) -> list[int]:
        return [int(self.ids[j]) for j in self.path]

    def path_score(self) -> float:
        """Score of the current path from the cached travel times."""
        if not self.path:
            return 0.0
        start, rows = self._rows()
        tau, total, prev = 0.0, 0.0, start
        rewards = self.scoring_rewards()
        for n, j in enumerate(self.path):
            tau += float(prev[j])
            total += math.exp(self._log_discount * tau) * float(rewards[j])
            prev = rows[n]
        return total


def _merge(a: list[int], b: list[int]) -> list[int]:
    return list(dict.fromkeys(a + b))
