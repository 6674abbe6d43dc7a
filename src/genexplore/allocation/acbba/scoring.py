"""Tasks, the allocator config, travel times and the CBBA path score.

The score of an agent's path ``p = [p_0, ..., p_{m-1}]`` is

    S(p) = sum_n discount ** tau_n * reward(p_n),

with ``tau_n`` the expected arrival time (seconds) at ``p_n`` when the agent drives the path in
order from its current position.  Travel times come from a pluggable callable
``travel_time(agent_id, from_xy, to_xy) -> seconds``; it is always called vectorised, with
``from_xy`` of shape ``(2,)`` and ``to_xy`` of shape ``(n, 2)``, and must return ``n`` seconds
(``inf`` for an unreachable target).  Task -> task times should be symmetric
(``d(a, b) == d(b, a)``, true of straight lines and of geodesics on a grid): one cached row from
a task serves as the times both from and to it, so with asymmetric task legs the marginal
gains (hence scores) are approximate, though the allocation still converges (bids are capped,
see :mod:`genexplore.allocation.acbba`).  The row from the agent's position is only read forward, so
robot -> task times may be anything (e.g. geodesic while task legs are straight).  Vectorised
calls let a grid planner answer a whole row with one distance field.  :class:`TravelCache` keeps one row per source
(the agent's position, or a task) so each source is planned once until the agent moves or the
cache is cleared.

:func:`insertion_gains` evaluates, for every task at once, the best place to insert it into a
path and the marginal score that brings: the inner loop of bundle construction.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Protocol

import numpy as np

from genexplore.core.config import check_int, check_number, check_positive, check_range
from genexplore.core.errors import InputError

__all__ = [
    "ACBBAConfig",
    "Task",
    "TravelCache",
    "TravelTime",
    "insertion_gains",
    "path_score",
    "straight_line_travel",
]


class TravelTime(Protocol):
    """``travel_time(agent_id, from_xy (2,), to_xy (n, 2)) -> (n,) seconds``."""

    def __call__(self, agent_id: int, from_xy: np.ndarray, to_xy: np.ndarray) -> np.ndarray: ...


@dataclasses.dataclass(frozen=True)
class Task:
    """A place worth visiting: ``reward`` is the ``c_j`` of the score (>= 0)."""

    task_id: int
    x_m: float
    y_m: float
    reward: float

    def __post_init__(self) -> None:
        # the mission builds thousands per trial from plain Python numbers: a short check for
        # those (a NaN or infinity anywhere makes the sum non-finite and takes the long path)
        if (type(self.task_id) is int and type(self.x_m) is float and type(self.y_m) is float
                and type(self.reward) is float and self.reward >= 0.0
                and math.isfinite(self.x_m + self.y_m + self.reward)):
            return
        check_int("task_id", self.task_id)
        for name in ("x_m", "y_m"):
            check_number(f"Task {self.task_id}: {name}", getattr(self, name))
        check_positive(f"Task {self.task_id}: reward", self.reward, allow_zero=True)


@dataclasses.dataclass(frozen=True)
class ACBBAConfig:
    """Allocator settings.

    ``bundle_size``: most tasks one agent holds (``L_t`` in CBBA).  ``discount``: the
    ``lambda`` of the score, in (0, 1].  ``speed_mps``: speed of the default straight-line
    travel time.  ``rebroadcast_period_s``: period of each agent's full-state rebroadcast,
    which repairs lost messages; ``None`` picks ``5 * latency_s + latency_jitter_s`` of the
    network when it loses messages, and no periodic rebroadcast otherwise (a range limit needs
    none: agents back in reach exchange their whole state when the next run starts); ``0``
    turns it off.  ``quiet_time_s``: how long
    nothing may change (with only periodic rebroadcasts in flight) before a run counts as quiet;
    ``None`` means two rebroadcast periods.  ``time_eps_s``: timestamps closer than this are
    the same piece of information (0: exact comparison; agents' stamps are strictly
    increasing, so leave it at 0 unless clocks are coarse).
    """

    bundle_size: int = 3
    discount: float = 0.95
    speed_mps: float = 1.0
    rebroadcast_period_s: float | None = None
    quiet_time_s: float | None = None
    time_eps_s: float = 0.0

    def __post_init__(self) -> None:
        check_int("bundle_size", self.bundle_size, 1, 1000)
        if not (0.0 < check_number("discount", self.discount) <= 1.0):
            raise InputError(f"discount must be in (0, 1], got {self.discount!r}")
        check_positive("speed_mps", self.speed_mps)
        if self.rebroadcast_period_s is not None:
            check_positive("rebroadcast_period_s", self.rebroadcast_period_s, allow_zero=True)
        if self.quiet_time_s is not None:
            check_positive("quiet_time_s", self.quiet_time_s)
        check_range("time_eps_s", self.time_eps_s, 0.0, 1.0)


def straight_line_travel(speed_mps: float) -> Callable[[int, np.ndarray, np.ndarray], np.ndarray]:
    """Travel time = Euclidean distance / ``speed_mps``, the same for every agent."""
    check_positive("speed_mps", speed_mps)

    def travel_time(agent_id: int, from_xy: np.ndarray, to_xy: np.ndarray) -> np.ndarray:
        diff = np.asarray(to_xy, dtype=float) - np.asarray(from_xy, dtype=float)
        return np.hypot(diff[:, 0], diff[:, 1]) / speed_mps

    return travel_time


class TravelCache:
    """Rows of travel times from a source (agent position or task) to every known task.

    Rows are aligned with the owner's task arrays and kept in step with them: new tasks extend
    the cached rows (one vectorised call per cached source), removed tasks delete columns, a
    new agent position drops the position row.  ``clear()`` forgets everything (call it when
    the map behind a planner-based travel time changes).
    """

    def __init__(self, agent_id: int, travel_time: TravelTime) -> None:
        self.agent_id = agent_id
        self.travel_time = travel_time
        self._rows: dict[object, np.ndarray] = {}
        self._sources: dict[object, np.ndarray] = {}
        self.n_calls = 0

    def _call(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        self.n_calls += 1
        out = np.asarray(self.travel_time(self.agent_id, src, dst), dtype=float)
        if out.shape != (dst.shape[0],):
            raise InputError(
                f"travel_time returned shape {out.shape}, expected ({dst.shape[0]},) seconds"
            )
        if np.any(out < 0) or np.any(np.isnan(out)):
            raise InputError("travel_time returned a negative or NaN time")
        return out

    def row(self, key: object, src_xy: np.ndarray, task_xy: np.ndarray) -> np.ndarray:
        """Times from ``src_xy`` (named ``key``) to all tasks ``task_xy`` (n, 2)."""
        row = self._rows.get(key)
        if row is None:
            row = self._call(np.asarray(src_xy, dtype=float), task_xy)
            self._rows[key] = row
            self._sources[key] = np.asarray(src_xy, dtype=float)
        return row

    def extend(self, new_xy: np.ndarray) -> None:
        """New tasks were appended to the owner's arrays."""
        if new_xy.shape[0] == 0:
            return
        for key, row in self._rows.items():
            self._rows[key] = np.concatenate([row, self._call(self._sources[key], new_xy)])

    def delete(self, keep: np.ndarray, removed_keys: list[object]) -> None:
        """Tasks were removed: ``keep`` is the boolean mask of surviving columns."""
        for key in removed_keys:
            self._rows.pop(key, None)
            self._sources.pop(key, None)
        for key, row in self._rows.items():
            self._rows[key] = row[keep]

    def drop(self, key: object) -> None:
        self._rows.pop(key, None)
        self._sources.pop(key, None)

    def clear(self) -> None:
        self._rows.clear()
        self._sources.clear()


def path_score(
    start_xy: tuple[float, float] | np.ndarray,
    path_xy: np.ndarray,
    rewards: np.ndarray,
    discount: float,
    travel: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> float:
    """``S = sum_n discount ** tau_n * c_n`` for a path, independently of any cache.

    ``travel(from_xy, to_xy (1, 2)) -> (1,)`` seconds.  Used by tests and the brute force as
    the reference the agents' incremental bids must add up to.
    """
    here = np.asarray(start_xy, dtype=float)
    tau = 0.0
    total = 0.0
    for xy, reward in zip(np.asarray(path_xy, dtype=float).reshape(-1, 2), rewards):
        tau += float(travel(here, xy[None, :])[0])
        total += discount**tau * float(reward)
        here = xy
    return total


def insertion_gains(
    start_row: np.ndarray,
    path_rows: list[np.ndarray],
    path_idx: list[int],
    rewards: np.ndarray,
    log_discount: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Best marginal score and insertion position of every task into one path.

    ``start_row[j]``: time from the agent to task ``j``; ``path_rows[n][j]``: time between path
    task ``n`` and task ``j`` (read in both directions:
    exact when task -> task times are symmetric);
    ``path_idx``: the path's task indices.  Inserting ``j`` at position ``n`` (between ``prev``
    and ``next``) makes ``j`` arrive at ``T_prev + d(prev, j)`` and delays every later task by
    ``d(prev, j) + d(j, next) - d(prev, next)``, scaling their summed discounted rewards by
    ``discount ** delay``.  Returns ``(gain, position)`` over all tasks; path tasks and
    unreachable tasks get ``-inf``.  Cost: ``len(path) + 1`` vector operations over the tasks.
    """
    m = len(path_idx)
    n_tasks = start_row.shape[0]
    best = np.full(n_tasks, -np.inf)
    best_pos = np.zeros(n_tasks, dtype=np.intp)
    if n_tasks == 0:
        return best, best_pos
    arrive = np.empty(m)
    t = 0.0
    prev_row = start_row
    for n, j in enumerate(path_idx):
        t += prev_row[j]
        arrive[n] = t
        prev_row = path_rows[n]
    # discounted value of the path from position n to its end
    tail = np.cumsum((np.exp(log_discount * arrive) * rewards[path_idx])[::-1])[::-1]
    prev_row = start_row
    prev_time = 0.0
    with np.errstate(invalid="ignore"):
        for n in range(m + 1):
            gain = np.exp(log_discount * (prev_time + prev_row)) * rewards
            if n < m:
                delay = prev_row + path_rows[n] - prev_row[path_idx[n]]
                gain -= (1.0 - np.exp(log_discount * delay)) * tail[n]
            better = gain > best
            best[better] = gain[better]
            best_pos[better] = n
            if n < m:
                prev_time = arrive[n]
                prev_row = path_rows[n]
    if m:
        best[path_idx] = -np.inf
    return best, best_pos
