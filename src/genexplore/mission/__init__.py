"""The exploration mission: robots, a lidar, map prediction, generative entropy, ACBBA.

One trial of the paper's "Simulated Exploration Experiments" (Section "Problem Definition and
Approach" for the data flow)::

    every dt_s:     robots move along their planned paths at speed_mps; each lidar scans the
                    truth; seen cells are fused perfectly into the team map and the robot's
                    own map; a path cut by a newly seen obstacle is re-planned.
    every 2.5 s:    the predictor completes the team map (K samples); the generative entropy
                    folds the predictions in; the task pool is updated (frontier tasks added,
                    reached / blocked tasks removed); rewards are recomputed under the
                    selected setting and ACBBA re-allocates over its simulated network
                    (the Team is kept and warm-started across calls; another allocator can
                    be injected); metrics are logged.

The package has one module per job:

* :mod:`~genexplore.mission.config`: :class:`MissionConfig`, a value valid by itself;
* :mod:`~genexplore.mission.log`: :class:`TrialLog` (what a trial leaves, saved and loaded)
  and the recorder that builds it;
* :mod:`~genexplore.mission.world`: the world (truth, observable cells, outside is wall), the
  team map, the robots and the one motion rule (path following at speed, never into an
  obstacle, re-planning when a new obstacle cuts a path), shared with the learning
  environment; and the trial's random-stream layout (:func:`mission_streams`);
* :mod:`~genexplore.mission.plugins`: the :class:`Allocator` and :class:`Planner` protocols,
  their registries (:data:`ALLOCATORS`, :data:`PLANNERS`) and the defaults (ACBBA, the grid
  planner), injected into the simulation;
* :mod:`~genexplore.mission.loop`: the simulation (sense, predict, update the uncertainty,
  allocate, move, log), one method each;
* :mod:`~genexplore.mission.trial`: :func:`run_trial` and the robots' starts.

Decisions the paper leaves open (tested in ``tests/mission/``):

* **Predictions in every reward setting.**  The predictor runs in the ``constant`` and
  ``visible`` settings too: the predicted-map accuracy is what the experiment compares.
* **Motion.**  A robot follows the first task of its ACBBA path (then the next one, when it
  reaches a task before the next allocation) along a path planned on the known team map
  (unknown treated as free).  The simulator refuses any motion into a truly occupied cell or
  off the map: the robot stops there and re-plans (this never happens in practice, because
  the lidar sees a wall 10 m before the robot can touch it, but it makes "robots never enter
  occupied cells" a guarantee rather than a hope).
* **Reaching a task.**  A task is reached when the robot comes within
  ``tasks.reach_radius_m`` of it; the robot then drives on to the next task of its path.  The
  task pool is told every position the robots passed since the last update, so a task that a
  robot drove through between two allocations is removed as reached.
* **Travel times for ACBBA.**  From a robot to a task: the geodesic on the known map (the
  planner's cost map from the robot's cell, unknown = free), so walls are routed around; from
  a task to a task: the straight line (a geodesic row per task per allocation would cost one
  Dijkstra per task).  Both are symmetric, as ACBBA's travel cache requires.
  ``travel="straight"`` uses straight lines throughout (faster: no Dijkstra per robot per
  allocation; walls are then only seen by the path planner).
* **Starts.**  See :func:`choose_starts`.
* **Allocation budget.**  One ACBBA run normally settles in about a hundred messages; a run
  is cut after ``acbba_max_messages`` (logged as ``converged = False``; robots follow the
  bundles they hold, and the messages still in flight are delivered in the next run), so a
  rare oscillating run cannot stall the simulation.
* **Stop.**  At ``time_cap_s``, when the explored fraction reaches ``stop_coverage``, or when
  no task remains and every robot is idle.

The package's names are loaded on first use (PEP 562 ``__getattr__``): ``import
genexplore.mission.config`` loads the config module and what it imports, not the simulation,
the trial runner or the predictors.  (The config's field types still bring numba and scipy
along: ``LidarConfig`` lives beside the lidar's numba kernels in :mod:`genexplore.robot.lidar`
and ``TaskConfig`` beside the task pool in :mod:`genexplore.allocation.tasks`, so the CLI's
help texts still read the defaults from the source, ``cli.experiment_cmd.source_defaults``.)
"""

import importlib
from typing import TYPE_CHECKING, Any

#: Each public name and the submodule that defines it.
_SOURCES = {
    "config": ("DEFAULT_FALLBACK_WEIGHT", "DEFAULT_SIGNAL", "DEFAULT_TASK_PRESET", "MAX_SPEED_MPS",
               "SCORED_SIGNALS", "SETTINGS", "START_MODES", "TRAVEL_MODES", "MissionConfig",
               "apply_setting", "available_settings"),
    "log": ("LOG_FORMAT", "METRIC_COLUMNS", "SERIES_COLUMNS", "TrialLog", "TrialRecorder"),
    "loop": ("Simulation",),
    "plugins": ("ALLOCATORS", "PLANNERS", "AllocationRequest", "Allocator", "Assignment", "Planner",
                "register_allocator", "register_planner"),
    "trial": ("check_predictor_name", "choose_starts", "run_trial"),
    "world": ("STREAMS", "mission_streams"),
}
_MODULE_OF = {name: module for module, names in _SOURCES.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    # not cached here: the name is always the submodule's (a test that patches
    # genexplore.mission.trial.run_trial patches genexplore.mission.run_trial with it)
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULE_OF))


if TYPE_CHECKING:  # for type checkers and IDEs: the names as if imported eagerly
    from genexplore.mission.config import (
        DEFAULT_FALLBACK_WEIGHT,
        DEFAULT_SIGNAL,
        DEFAULT_TASK_PRESET,
        MAX_SPEED_MPS,
        SCORED_SIGNALS,
        SETTINGS,
        START_MODES,
        TRAVEL_MODES,
        MissionConfig,
        apply_setting,
        available_settings,
    )
    from genexplore.mission.log import LOG_FORMAT, METRIC_COLUMNS, SERIES_COLUMNS, TrialLog, TrialRecorder
    from genexplore.mission.loop import Simulation
    from genexplore.mission.plugins import (
        ALLOCATORS,
        PLANNERS,
        AllocationRequest,
        Allocator,
        Assignment,
        Planner,
        register_allocator,
        register_planner,
    )
    from genexplore.mission.trial import check_predictor_name, choose_starts, run_trial
    from genexplore.mission.world import STREAMS, mission_streams

__all__ = [
    "ALLOCATORS",
    "PLANNERS",
    "STREAMS",
    "AllocationRequest",
    "Allocator",
    "Assignment",
    "Planner",
    "mission_streams",
    "register_allocator",
    "register_planner",
    "DEFAULT_FALLBACK_WEIGHT",
    "DEFAULT_SIGNAL",
    "DEFAULT_TASK_PRESET",
    "SCORED_SIGNALS",
    "SETTINGS",
    "apply_setting",
    "available_settings",
    "LOG_FORMAT",
    "MAX_SPEED_MPS",
    "METRIC_COLUMNS",
    "SERIES_COLUMNS",
    "START_MODES",
    "TRAVEL_MODES",
    "MissionConfig",
    "Simulation",
    "TrialLog",
    "TrialRecorder",
    "check_predictor_name",
    "choose_starts",
    "run_trial",
]
