"""The experiment on the user's map files (``genexplore experiment --maps``).

With ``maps`` trial ``i`` explores the map file ``maps[i]`` instead of a town, with the same
trial generator ``default_rng(SeedSequence([seed, i]))``.  Each map's digest
(:func:`grid_digest`: its cells, shape, resolution and origin, whatever the file format) is
stored in ``experiment.json``, so that a resume after the file changed is refused, and every
map is read, compared with its digest and checked for room to start the team
(:func:`check_maps`) before the first trial runs, so a bad map fails at once with its name
rather than in a worker.  A map trial runs the reward's setting scaled to the map's cell size
and the predictor at its training resolution
(:class:`~genexplore.predictors.resampled.ResampledPredictor`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.errors import InputError
from genexplore.core.fileio import check_path_text
from genexplore.experiment.config import ExperimentConfig
from genexplore.mission import MissionConfig, TrialLog, run_trial

#: The file names a ``--maps`` folder is searched for (a YAML's PGM/PNG is read through it).
MAP_SUFFIXES = (".yaml", ".yml", ".npy", ".npz")


def _is_map_file(path: Path) -> bool:
    """A file with a map suffix that is not a YAML map's building-label sidecar
    (``<stem>.labels.npz``, :func:`genexplore.world.mapio.labels_path`), which holds no grid."""
    name = path.name.lower()
    return path.is_file() and path.suffix.lower() in MAP_SUFFIXES and not name.endswith(".labels.npz")


def resolve_maps(spec: str | Path) -> list[Path]:
    """The map files of ``--maps``: a folder (its ``.yaml``/``.yml``/``.npy``/``.npz`` files, by
    name, without the label sidecars of YAML maps), one map file, or a glob pattern (the map
    files it matches, by name).  Raises
    :class:`InputError` naming ``spec`` when it gives no map file."""
    import glob

    text = str(spec)
    if not text.strip():  # '' would silently mean the current folder
        raise InputError("map files: the name is empty; give a folder, a map file or a glob")
    check_path_text(text, "map files")  # a NUL byte or an over-long name: one line, no traceback
    path = Path(text).expanduser()
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if _is_map_file(p))
        if not found:
            raise InputError(f"map folder {text} holds no map file ({', '.join(MAP_SUFFIXES)})")
        return [p.resolve() for p in found]
    if path.is_file():
        return [path.resolve()]
    if not glob.has_magic(text):
        raise InputError(f"map files {text}: no such folder or map file (give a folder, a map file or a glob)")
    matched = sorted(Path(m) for m in glob.glob(str(path), recursive=True))
    found = [p for p in matched if _is_map_file(p)]
    if not found:
        raise InputError(f"map files {text}: the glob matches no map file ({', '.join(MAP_SUFFIXES)})")
    return [p.resolve() for p in found]


def grid_digest(grid: Any) -> str:
    """SHA-256 of a grid's content (cells, shape, resolution, origin), whatever file format it
    came from: what a resume compares, so a map edited after the run started is noticed."""
    import hashlib

    h = hashlib.sha256()
    h.update(json.dumps({"shape": list(grid.shape), "resolution_m": float(grid.resolution_m),
                         "origin_m": [float(v) for v in grid.origin_m]}, sort_keys=True).encode())
    h.update(np.ascontiguousarray(grid.cells, dtype=np.uint8).tobytes())
    return h.hexdigest()


def load_maps(paths: list[Path] | tuple[str, ...]) -> list[Any]:
    """Every map of ``paths`` read with :func:`genexplore.world.mapio.load_map` (a bad one raises
    :class:`InputError` naming its file), before any trial runs."""
    from genexplore.world.mapio import load_map

    return [load_map(p) for p in paths]


def map_mission(config: ExperimentConfig, reward: str, trial: int, grid: Any) -> MissionConfig:
    """The mission of a map trial: the reward's setting, scaled to the map's cell size
    (:func:`genexplore.mission.trial.scale_to_resolution`)."""
    from genexplore.mission.trial import scale_to_resolution

    return scale_to_resolution(config.mission_for(reward, trial), grid.resolution_m)


def check_maps(config: ExperimentConfig, grids: list[Any] | None = None) -> None:
    """Before any trial: every map reads, has the digest stored in the config, and has room to
    start the team (:func:`genexplore.mission.trial.choose_starts`); else :class:`InputError`
    naming the map file."""
    from genexplore.mission.trial import choose_starts

    grids = load_maps(config.maps) if grids is None else grids
    for i, (path, digest, grid) in enumerate(zip(config.maps, config.map_digests, grids)):
        if grid_digest(grid) != digest:
            raise InputError(f"map {path} changed since this experiment started (its digest differs); "
                             f"use another output folder")
        mission = map_mission(config, config.rewards[0], i, grid)
        try:
            choose_starts(grid, mission, np.random.default_rng(0))
        except InputError as exc:
            raise InputError(f"map {path}: {exc}") from None


def run_map_trial(config: ExperimentConfig, reward: str, trial: int, rng: np.random.Generator,
                  predictor: Any, sampler: Any = None) -> TrialLog:
    """Trial ``trial`` of ``reward`` on the map file ``maps[trial]`` (refused when the file no
    longer has its stored digest), with ``predictor`` (loaded from the config when ``None``)
    and, when the setting names one, ``sampler`` (loaded from it when ``None``)."""
    from genexplore.predictors.resampled import ResampledPredictor
    from genexplore.world.mapio import load_map

    path = config.maps[trial]
    grid = load_map(path)
    if grid_digest(grid) != config.map_digests[trial]:
        raise InputError(f"map {path} changed since this experiment started (its digest differs)")
    if predictor is None:
        from genexplore.predictors import load_predictor

        predictor = load_predictor(config.mission.predictor)
    mission = map_mission(config, reward, trial, grid)
    if mission.sampler:  # the sampler sees the map at its model's cell size too
        if sampler is None:
            from genexplore.predictors import load_predictor

            sampler = load_predictor(mission.sampler)
        sampler = ResampledPredictor(sampler, grid.resolution_m, large=config.large_maps)
    else:
        sampler = None
    log = run_trial(grid, mission, rng, predictor=ResampledPredictor(predictor, grid.resolution_m,
                                                                      large=config.large_maps),
                    sampler=sampler)
    # The trial's world under the key a town's metadata uses: its seed (seed, trial) is what
    # pairs the trials of the rewards (genexplore.experiment.uncertainty.trial_index), whatever the map.
    log.meta["town"] = {"map_file": str(path), "sha256": config.map_digests[trial],
                        "seed": [int(config.seed), int(trial)]}
    return log

