"""The paper's exploration experiment: reward settings x trials, resumable, in parallel.

``run_experiment`` runs every reward setting on the same trials: trial ``i`` explores the town
of seed ``(seed, i)`` (:func:`genexplore.world.town.town_from_seed`) with the trial generator
``default_rng(SeedSequence([seed, i]))``, whatever the reward, so every reward starts its
robots from the same cells of the same map (the start stream is split off that generator
first, see :mod:`genexplore.mission`).  Results do not depend on the number of workers or the
backend: each trial is computed from its own seeds alone, with torch pinned to one thread in
the trial (CPU kernels may reduce in a different order on more threads).

Layout of the output folder::

    DIR/experiment.json            the resolved config (a rerun with another config is refused)
    DIR/trials/<reward>/<i>/       one TrialLog per trial, saved atomically when it finishes
    DIR/results.png                explored fraction and predicted-map accuracy over time
    DIR/thresholds.md, .csv        time to reach each threshold, with the paper's figures
    DIR/figure_entropy.png         team map and entropy at 20/35/50 % explored (Figs. 1-2)
    DIR/animation.gif              one trial with the entropy overlay

With ``maps`` (``genexplore experiment --maps``) trial ``i`` explores the user's map file
``maps[i]`` instead of a town, with the same trial generator; the map's digest is stored in
``experiment.json`` so that a resume after the file changed is refused.  A team-size sweep
(:func:`run_sweep`, ``--robots 1,3,5,10``) runs one such experiment per team size on the same
towns or maps and seeds (so the sizes are paired trial by trial)::

    DIR/sweep.json                 the sweep's team sizes and base config
    DIR/robots-<N>/                one whole experiment (the layout above) for team size N
    DIR/team_size.png              time to each threshold against team size (median, IQR)
    DIR/team_size.csv, .md         the same numbers as a table

A rerun into the same folder skips finished trials (resume after a kill) and rebuilds the
figures and tables from all trial logs.  A run holds an OS lock on ``DIR/.lock`` while it
writes (:func:`genexplore.core.fileio.exclusive_lock`), so a second run on the same folder is
refused at once; the lock dies with its process, so a killed run never blocks the resume,
which first deletes the half-written ``trials/<reward>/.<i>.tmp-*`` folders it left.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.config import (
    check_choice,
    check_int,
    check_positive,
    config_differences,
    from_dict,
    resume_refused,
    to_dict,
)
from genexplore.core.errors import InputError
from genexplore.core.fileio import atomic_write_text, check_path_text, exclusive_lock
from genexplore.core.parallel import check_backend, run_jobs
from genexplore.mission import MissionConfig, TrialLog, available_settings, run_trial
from genexplore.world.town import TownConfig

EXPERIMENT_FORMAT = "genexplore-experiment-v1"

Job = tuple[str, int]


@dataclass(frozen=True)
class ExperimentConfig:
    """The reward settings, the number of trials, the base seed and the per-trial configs.

    ``rewards`` names reward settings (:func:`genexplore.mission.available_settings`: the
    registered rewards and ``generative-paper``, the paper's literal belief and task set); each
    runs on ``mission`` with the fields its setting pins (:func:`genexplore.mission.apply_setting`),
    so ``mission.reward`` is ignored.  ``animate_reward`` and
    ``animate_trial`` name the trial whose animation frames are recorded (every
    ``frame_period_s``); the default reward is ``generative`` when it is run, else the first.
    ``maps`` (with one ``map_digests`` entry each, :func:`grid_digest`) replaces the towns by
    map files, trial ``i`` exploring ``maps[i]`` (``trials`` must equal their number), with
    the predictor at its training resolution (:class:`~genexplore.predictors.resampled.ResampledPredictor`,
    ``large_maps``: how a map larger than the model's input is predicted).
    """

    rewards: tuple[str, ...] = ("constant", "visible", "generative")
    trials: int = 10
    seed: int = 0
    mission: MissionConfig = field(default_factory=MissionConfig)
    town: TownConfig = field(default_factory=TownConfig)
    animate_reward: str | None = None
    animate_trial: int = 0
    frame_period_s: float = 2.5
    maps: tuple[str, ...] = ()
    map_digests: tuple[str, ...] = ()
    large_maps: str = "tile"

    def __post_init__(self) -> None:
        rewards = tuple(self.rewards)
        if not rewards:
            raise InputError(f"rewards must name at least one of: {', '.join(available_settings())}")
        for r in rewards:
            check_choice("reward", r, available_settings())
        if len(set(rewards)) != len(rewards):
            raise InputError(f"rewards must not repeat, got {', '.join(rewards)}")
        object.__setattr__(self, "rewards", rewards)
        check_int("trials", self.trials, 1, 100_000)
        check_int("seed", self.seed, 0)
        if not isinstance(self.mission, MissionConfig):
            raise InputError(f"mission must be a MissionConfig, got {type(self.mission).__name__}")
        if not isinstance(self.town, TownConfig):
            raise InputError(f"town must be a TownConfig, got {type(self.town).__name__}")
        if self.animate_reward is None:
            object.__setattr__(self, "animate_reward", "generative" if "generative" in rewards else rewards[0])
        check_choice("animate_reward", self.animate_reward, rewards)
        check_int("animate_trial", self.animate_trial, 0, self.trials - 1)
        check_positive("frame_period_s", self.frame_period_s)
        maps = tuple(str(m) for m in self.maps)
        digests = tuple(str(d) for d in self.map_digests)
        object.__setattr__(self, "maps", maps)
        object.__setattr__(self, "map_digests", digests)
        if maps and len(maps) != self.trials:
            raise InputError(f"trials must equal the number of maps ({len(maps)}): each trial is one map, "
                             f"got trials={self.trials}")
        if len(digests) != len(maps):
            raise InputError(f"map_digests must give one digest per map ({len(maps)}), got {len(digests)}")
        from genexplore.predictors.resampled import LARGE_MODES

        check_choice("large_maps", self.large_maps, LARGE_MODES)

    def jobs(self) -> list[Job]:
        """Every (reward, trial) pair, trial-major so partial results cover all rewards."""
        return [(r, i) for i in range(self.trials) for r in self.rewards]

    def mission_for(self, reward: str, trial: int) -> MissionConfig:
        animate = reward == self.animate_reward and trial == self.animate_trial
        return dataclasses.replace(self.mission.with_setting(reward),
                                   frame_period_s=self.frame_period_s if animate else 0.0)

    def to_dict(self) -> dict[str, Any]:
        """The config as a dict; ``maps``, ``map_digests`` and ``large_maps`` only when maps are
        given, so that a town experiment's ``experiment.json`` is the one written before maps
        existed (and an older folder still resumes)."""
        out = to_dict(self)
        if not self.maps:
            for key in ("maps", "map_digests", "large_maps"):
                out.pop(key)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ExperimentConfig":
        return from_dict(cls, data)


def trial_dir(out: str | Path, reward: str, trial: int) -> Path:
    return Path(out) / "trials" / reward / str(trial)


def is_finished(out: str | Path, reward: str, trial: int) -> bool:
    return (trial_dir(out, reward, trial) / "log.json").is_file()


def run_one_trial(config: ExperimentConfig, reward: str, trial: int, predictor: Any = None) -> TrialLog:
    """Trial ``trial`` of ``reward``: the town of seed (seed, trial) (or the map file
    ``maps[trial]``), the trial's own generator."""
    from genexplore.world.town import town_from_seed

    rng = np.random.default_rng(np.random.SeedSequence([int(config.seed), int(trial)]))
    if config.maps:
        return _run_map_trial(config, reward, trial, rng, predictor)
    town = town_from_seed((int(config.seed), int(trial)), config.town)
    return run_trial(town, config.mission_for(reward, trial), rng, predictor=predictor)


# -- user maps ----------------------------------------------------------------------------------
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
    check_path_text(text, "--maps")  # a NUL byte or an over-long name: one line, no traceback
    path = Path(text).expanduser()
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if _is_map_file(p))
        if not found:
            raise InputError(f"--maps folder {text} holds no map file ({', '.join(MAP_SUFFIXES)})")
        return [p.resolve() for p in found]
    if path.is_file():
        return [path.resolve()]
    if not glob.has_magic(text):
        raise InputError(f"--maps {text}: no such folder or map file (give a folder, a map file or a glob)")
    matched = sorted(Path(m) for m in glob.glob(str(path), recursive=True))
    found = [p for p in matched if _is_map_file(p)]
    if not found:
        raise InputError(f"--maps {text}: the glob matches no map file ({', '.join(MAP_SUFFIXES)})")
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
                             f"use another --out")
        mission = map_mission(config, config.rewards[0], i, grid)
        try:
            choose_starts(grid, mission, np.random.default_rng(0))
        except InputError as exc:
            raise InputError(f"map {path}: {exc}") from None


def _run_map_trial(config: ExperimentConfig, reward: str, trial: int, rng: np.random.Generator,
                   predictor: Any) -> TrialLog:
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
    log = run_trial(grid, mission, rng, predictor=ResampledPredictor(predictor, grid.resolution_m,
                                                                      large=config.large_maps))
    # The trial's world under the key a town's metadata uses: its seed (seed, trial) is what
    # pairs the trials of the rewards (genexplore.experiment.uncertainty.trial_index), whatever the map.
    log.meta["town"] = {"map_file": str(path), "sha256": config.map_digests[trial],
                        "seed": [int(config.seed), int(trial)]}
    return log


# -- workers ------------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _load_predictor(name: str) -> Any:
    """The predictor of this process (loaded once per process and name)."""
    if _WORKER.get("name") != name:
        from genexplore.predictors import load_predictor

        _WORKER["predictor"] = load_predictor(name)
        _WORKER["name"] = name
    return _WORKER["predictor"]


def _single_thread() -> None:
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.set_num_threads(1)


def _worker_job(shared: tuple[dict[str, Any], str], reward: str, trial: int) -> Job:
    """Run one trial and save it into its folder; returns the job (works in any process).
    ``shared`` is ``(config as a dict, output folder)``, the same for every trial."""
    config_dict, out = shared
    config = ExperimentConfig.from_dict(config_dict)
    _single_thread()
    log = run_one_trial(config, reward, trial, predictor=_load_predictor(config.mission.predictor))
    log.save(trial_dir(out, reward, trial))
    return reward, trial


# -- orchestration ------------------------------------------------------------------------------
@dataclass
class ExperimentResult:
    """Where everything went, and how many trials were computed now vs found finished."""

    out: Path
    outputs: list[Path]
    computed: list[Job]
    skipped: list[Job]


def _check_or_write_config(out: Path, config: ExperimentConfig) -> None:
    path = out / "experiment.json"
    wanted = {"format": EXPERIMENT_FORMAT, "config": config.to_dict()}
    if path.is_file():
        from genexplore.core.fileio import read_json_file

        stored = read_json_file(path, "experiment config (remove it or use another --out)")
        if stored != wanted:
            diffs = config_differences(stored.get("config", {}) if isinstance(stored, dict) else {}, wanted["config"])
            raise InputError(resume_refused(f"the experiment in {out}", diffs,
                                            "use another output folder or the same options"))
        return
    if (out / "trials").exists():
        raise InputError(f"{out} has trials but no experiment.json; use another --out")
    atomic_write_text(path, json.dumps(wanted, indent=2, sort_keys=True) + "\n")


def run_experiment(
    config: ExperimentConfig,
    out: str | Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
) -> ExperimentResult:
    """Run (or resume) the experiment into ``out`` and write its figures and tables.

    ``workers``: local processes (default: the CPU count, at most the number of jobs; 1 runs
    in this process).  ``backend="ray"`` submits the trials to Ray (``address`` of a running
    cluster, or a local one).  Validates everything before any trial runs.
    """
    if not isinstance(config, ExperimentConfig):
        raise InputError(f"config must be an ExperimentConfig, got {type(config).__name__}")
    check_backend(backend, workers, address)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} exists and is not a folder")
    from genexplore.predictors import load_predictor

    if config.maps:
        check_maps(config)
    _WORKER["predictor"] = load_predictor(config.mission.predictor)  # fails early if missing
    _WORKER["name"] = config.mission.predictor
    out.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(out / ".lock", f"experiment folder {out}"):
        _check_or_write_config(out, config)
        _remove_stale_trial_folders(out)

        jobs = config.jobs()
        todo = [j for j in jobs if not is_finished(out, *j)]
        skipped = [j for j in jobs if j not in todo]
        stream = run_jobs(_worker_job, todo, (config.to_dict(), str(out)), backend=backend,
                          workers=workers, address=address)
        bar = None
        if progress and todo:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), desc="trials", unit="trial")
        computed: list[Job] = []
        try:
            for _, job in stream:
                computed.append(job)
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        outputs = write_outputs(out, config)
    return ExperimentResult(out=out, outputs=outputs, computed=computed, skipped=skipped)


def _remove_stale_trial_folders(out: Path) -> None:
    """Delete the ``trials/<reward>/.<i>.tmp-*`` folders of a killed run (``TrialLog.save``
    writes a trial there and renames it into place); under the lock none is in use."""
    import shutil

    for tmp in (out / "trials").glob("*/.*.tmp-*"):
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)


def load_logs(out: str | Path, config: ExperimentConfig) -> dict[str, list[TrialLog]]:
    """Every finished trial log of ``config`` in ``out``, per reward, in trial order."""
    logs: dict[str, list[TrialLog]] = {}
    for reward in config.rewards:
        logs[reward] = [TrialLog.load(trial_dir(out, reward, i))
                        for i in range(config.trials) if is_finished(out, reward, i)]
    return logs


def write_outputs(out: str | Path, config: ExperimentConfig) -> list[Path]:
    """(Re)build results.png, thresholds.md/.csv (+ thresholds_paired.csv), uncertainty.csv/.md,
    reliability.png, figure_entropy.png and animation.gif."""
    from genexplore.experiment import figures as figs
    from genexplore.experiment.uncertainty import write_uncertainty

    out = Path(out)
    logs = load_logs(out, config)
    outputs = [out / "experiment.json"]
    outputs.append(figs.results_figure(logs, out / "results.png"))
    outputs += figs.threshold_table(logs, out / "thresholds.csv", out / "thresholds.md")
    outputs += write_uncertainty(logs, out)
    snap_log = _pick_log(logs, config, prefer=("generative",), need="snapshots")
    if snap_log is not None:
        outputs.append(figs.entropy_figure(snap_log, out / "figure_entropy.png"))
    anim = _pick_log(logs, config, prefer=(config.animate_reward,), need="frames")
    if anim is not None:
        outputs.append(figs.animation(anim, out / "animation.gif"))
    return outputs


# -- team-size sweep ----------------------------------------------------------------------------
SWEEP_FORMAT = "genexplore-sweep-v1"

#: The team sizes a sweep (and ``--robots``) accepts: ACBBA is benchmarked up to 30 agents.
MAX_ROBOTS = 30


def sweep_dir(out: str | Path, n_robots: int) -> Path:
    """The sub-experiment folder of team size ``n_robots`` in a sweep folder."""
    return Path(out) / f"robots-{int(n_robots)}"


def check_team_sizes(robots: Any) -> tuple[int, ...]:
    """Distinct team sizes in 1..:data:`MAX_ROBOTS`, at least one, in increasing order."""
    sizes = tuple(check_int("robots", n, 1, MAX_ROBOTS) for n in robots)
    if not sizes:
        raise InputError("robots must give at least one team size")
    if len(set(sizes)) != len(sizes):
        raise InputError(f"robots must not repeat, got {', '.join(map(str, sizes))}")
    return tuple(sorted(sizes))


def sweep_configs(config: ExperimentConfig, robots: Any) -> dict[int, ExperimentConfig]:
    """One experiment per team size: ``config`` with ``mission.n_robots`` set, the rest (towns
    or maps, seeds, rewards) the same, so trial ``i`` pairs across team sizes."""
    return {n: dataclasses.replace(config, mission=dataclasses.replace(config.mission, n_robots=n))
            for n in check_team_sizes(robots)}


@dataclass
class SweepResult:
    """The sweep folder, its team-wide outputs, and each team size's :class:`ExperimentResult`."""

    out: Path
    outputs: list[Path]
    experiments: dict[int, ExperimentResult]


def run_sweep(config: ExperimentConfig, robots: Any, out: str | Path, **kwargs: Any) -> SweepResult:
    """Run (or resume) one experiment per team size of ``robots`` into ``out/robots-<N>``
    (:func:`run_experiment`, ``kwargs`` passed on) and write ``team_size.png`` and
    ``team_size.csv/.md`` from all their trial logs.  ``out/sweep.json`` records the sweep; a
    rerun with other team sizes or another base config is refused before any trial runs."""
    if not isinstance(config, ExperimentConfig):
        raise InputError(f"config must be an ExperimentConfig, got {type(config).__name__}")
    configs = sweep_configs(config, robots)
    check_backend(kwargs.get("backend", "local"), kwargs.get("workers"), kwargs.get("address"))
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} exists and is not a folder")
    if config.maps:  # every team size must fit every map before the first trial of any
        grids = load_maps(config.maps)
        for c in configs.values():
            check_maps(c, grids)
    from genexplore.predictors import load_predictor

    _WORKER["predictor"] = load_predictor(config.mission.predictor)  # fails before sweep.json
    _WORKER["name"] = config.mission.predictor
    wanted = {"format": SWEEP_FORMAT, "robots": list(configs), "config": config.to_dict()}
    path = out / "sweep.json"
    out.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(out / ".lock", f"sweep folder {out}"):
        if path.is_file():
            from genexplore.core.fileio import read_json_file

            stored = read_json_file(path, "sweep config (remove it or use another --out)")
            if stored != wanted:
                diffs = config_differences(stored if isinstance(stored, dict) else {}, wanted)
                raise InputError(resume_refused(f"the team-size sweep in {out}", diffs,
                                                "use another output folder or the same options"))
        elif any(p.name != ".lock" for p in out.iterdir()):
            raise InputError(f"{out} is not empty and holds no sweep.json; use another --out")
        else:
            atomic_write_text(path, json.dumps(wanted, indent=2, sort_keys=True) + "\n")
        results = {n: run_experiment(c, sweep_dir(out, n), **kwargs) for n, c in configs.items()}
        outputs = write_sweep_outputs(out, configs)
    return SweepResult(out=out, outputs=[path, *outputs], experiments=results)


def write_sweep_outputs(out: str | Path, configs: dict[int, ExperimentConfig]) -> list[Path]:
    """(Re)build ``team_size.png`` and ``team_size.csv/.md`` from every team size's trial logs."""
    from genexplore.experiment import figures as figs

    out = Path(out)
    logs = {n: load_logs(sweep_dir(out, n), c) for n, c in configs.items()}
    return [figs.team_size_figure(logs, out / "team_size.png"),
            *figs.team_size_table(logs, out / "team_size.csv", out / "team_size.md")]


def _pick_log(logs: dict[str, list[TrialLog]], config: ExperimentConfig, prefer: tuple,
              need: str) -> TrialLog | None:
    order = [r for r in prefer if r in logs] + [r for r in config.rewards if r not in prefer]
    for reward in order:
        for log in logs.get(reward, []):
            if getattr(log, need):
                return log
    return None
