"""One trial from start to end: choose the starts, load the predictor, run the simulation.

Randomness: the trial's generator is split with ``Generator.spawn`` into independent streams
(starts, tasks, network, predictor), so the starts depend only on the trial's seed, not on the
reward setting: every reward of one trial starts from the same cells.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from genexplore.config import check_instance
from genexplore.errors import InputError
from genexplore.grid import OccupancyGrid
from genexplore.mission.config import MissionConfig
from genexplore.mission.log import TrialLog
from genexplore.mission.loop import Simulation


def choose_starts(truth: OccupancyGrid, config: MissionConfig, rng: np.random.Generator) -> np.ndarray:
    """Start positions ``[n_robots, 2]`` (x_m, y_m, cell centres) on free edge cells.

    ``start="together"`` deploys the team at one random free edge cell and its nearest free
    edge neighbours at least ``start_spacing_m`` apart (a team dropped off at the map
    boundary); ``"scattered"`` picks distinct random edge cells.  Raises :class:`InputError`
    when the map has no free edge cell or too few for the team.
    """
    from genexplore.datagen.robots import BounceConfig, start_cells

    cand = start_cells(truth, BounceConfig(n_robots=config.n_robots, robot_radius_m=config.robot_radius_m))
    n = config.n_robots
    if config.start == "scattered":
        chosen = cand[rng.choice(len(cand), size=n, replace=False)]
    else:
        first = cand[rng.integers(len(cand))]
        order = np.argsort(np.hypot(*(cand - first).T), kind="stable")
        spacing = config.start_spacing_m / truth.resolution_m
        picked = [first]
        for idx in order:
            c = cand[idx]
            if all(np.hypot(*(c - p)) >= spacing - 1e-9 for p in picked):
                picked.append(c)
            if len(picked) == n:
                break
        if len(picked) < n:
            raise InputError(
                f"map has no {n} free edge cells at least start_spacing_m={config.start_spacing_m} m "
                f"apart for the team"
            )
        chosen = np.stack(picked)
    x, y = truth.cell_to_world(chosen[:, 0], chosen[:, 1])
    return np.stack([x, y], axis=1)


def run_trial(
    truth: Any,
    config: MissionConfig,
    rng: np.random.Generator,
    *,
    predictor: Any = None,
    progress: bool = False,
) -> TrialLog:
    """Run one exploration trial on ``truth`` (a :class:`~genexplore.town.Town` or an
    :class:`~genexplore.grid.OccupancyGrid`) and return its :class:`TrialLog`.

    ``predictor`` overrides ``config.predictor`` (an already loaded predictor, so that a batch of
    trials loads the model once); otherwise ``config.predictor`` is loaded here, and a name that
    names nothing is refused here.  Bad input (a map with no free edge cell to start from, more
    robots than start cells, an unknown predictor) raises :class:`InputError` before any work.
    """
    check_instance("config", config, MissionConfig)
    check_instance("rng", rng, np.random.Generator)
    town_meta = None
    if isinstance(truth, OccupancyGrid):
        grid = truth
    elif isinstance(getattr(truth, "grid", None), OccupancyGrid):
        grid = truth.grid
        town_meta = truth.metadata() if hasattr(truth, "metadata") else None
    else:
        raise InputError(f"truth must be a Town or an OccupancyGrid, got {type(truth).__name__}")
    rng_starts, *streams = rng.spawn(4)
    starts = choose_starts(grid, config, rng_starts)
    if predictor is None:
        from genexplore.predictors import load_predictor

        predictor = load_predictor(config.predictor)
    return Simulation(grid, config, predictor, starts, town_meta, streams).run(progress)
