"""What an allocator is: the protocol every task allocator of the mission implements.

Every prediction period the mission updates the task pool, prices the tasks under the reward,
and hands the allocator an :class:`AllocationRequest`: the team map, the robots' positions, the
pool with its task ids, positions and rewards, the uncertainty field, and the travel-time
function the mission prices travel with (robot -> task: geodesic on the known map).  The
allocator returns an :class:`Assignment`: per robot, a queue of task ids in driving order (the
robot drives to the first; ids that are not in the pool are ignored; a robot left out stays
idle), plus the messages it sent and whether it converged (logged).  An allocator may keep
state between calls (ACBBA's team is warm-started).  A factory builds one per trial from an
:class:`AllocatorSetup`.

The protocol lives in the allocation layer, beside the allocators (ACBBA in ``acbba/``, the
field's frontier baselines in ``frontier``); the mission registers them by name and injects
one (:mod:`genexplore.mission.plugins`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from genexplore.world.grid import OccupancyGrid

#: ``travel_time(robot_index, from_xy (2,), to_xy (n, 2)) -> (n,)`` seconds.
TravelTime = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class AllocationRequest:
    """What an allocator sees at one allocation (arrays are read-only views; do not keep them).

    ``team_map``: the fused map (unknown 0, free 1, occupied 2); ``positions_m``: ``[R, 2]``
    robot positions, row ``i`` = robot ``i``; ``task_ids`` ``[T]``, ``tasks_m`` ``[T, 2]`` and
    ``rewards`` ``[T]``: the pool's tasks and their rewards under the mission's reward;
    ``pool``: the :class:`~genexplore.allocation.tasks.TaskPool` itself; ``uncertainty``: the
    signal's field ``[H, W]`` (bits); ``travel_time``: the mission's travel times
    (:data:`TravelTime`); ``goals``: robot index -> the task it drives to now (robots without
    a goal are left out; an allocator with goal hysteresis reads it, others may ignore it)."""

    team_map: OccupancyGrid
    positions_m: np.ndarray
    task_ids: np.ndarray
    tasks_m: np.ndarray
    rewards: np.ndarray
    pool: Any
    uncertainty: np.ndarray
    travel_time: TravelTime
    goals: dict[int, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Assignment:
    """An allocator's answer: ``queues`` robot index -> task ids in driving order."""

    queues: dict[int, list[int]] = field(default_factory=dict)
    n_messages: int = 0
    converged: bool = True


@dataclass(frozen=True, eq=False)
class AllocatorSetup:
    """What an allocator factory gets once per trial: ``config`` (the
    :class:`~genexplore.mission.config.MissionConfig`), ``rng`` (the trial's network stream),
    ``starts_m`` ``[R, 2]`` and ``travel_time`` (the same function the requests carry)."""

    config: Any
    rng: np.random.Generator
    starts_m: np.ndarray
    travel_time: TravelTime


@runtime_checkable
class Allocator(Protocol):
    """Decides, every prediction period, which tasks each robot drives to (module docstring)."""

    def allocate(self, request: AllocationRequest) -> Assignment: ...


