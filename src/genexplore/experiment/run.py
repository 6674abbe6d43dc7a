"""The paper's exploration experiment: reward settings x trials, resumable, in parallel.

``run_experiment`` runs every reward setting on the same trials: trial ``i`` explores the town
of seed ``(seed, i)`` (:func:`genexplore.world.town.town_from_seed`) with the trial generator
``default_rng(SeedSequence([seed, i]))``, whatever the reward, so every reward starts its
robots from the same cells of the same map (the start stream is split off that generator
first, see :mod:`genexplore.mission`).  Results do not depend on the number of workers or the
backend: each trial is computed from its own seeds alone, with torch pinned to one thread in
the trial (CPU kernels may reduce in a different order on more threads).  With ``maps`` a
trial explores a map file instead (:mod:`genexplore.experiment.maps`); a team-size sweep runs
one such experiment per team size (:mod:`genexplore.experiment.sweep`).

Layout of the output folder::

    DIR/experiment.json            the resolved config (a rerun with another config is refused)
    DIR/trials/<reward>/<i>/       one TrialLog per trial, saved atomically when it finishes
    DIR/results.png                explored fraction and predicted-map accuracy over time
    DIR/thresholds.md, .csv        time to reach each threshold, with the paper's figures
    DIR/figure_entropy.png         team map and entropy at 20/35/50 % explored (Figs. 1-2)
    DIR/animation.gif              one trial with the entropy overlay

A rerun into the same folder skips finished trials (resume after a kill) and rebuilds the
figures and tables from all trial logs.  A run holds an OS lock on ``DIR/.lock`` while it
writes (:func:`genexplore.core.fileio.exclusive_lock`), so a second run on the same folder is
refused at once; the lock dies with its process, so a killed run never blocks the resume,
which first deletes the half-written ``trials/<reward>/.<i>.tmp-*`` folders it left.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.config import config_differences, resume_refused
from genexplore.core.errors import InputError
from genexplore.core.fileio import atomic_write_text, exclusive_lock, remove_atomic_leftovers
from genexplore.core.parallel import check_backend, run_jobs
from genexplore.experiment.config import EXPERIMENT_FORMAT, ExperimentConfig, Job
from genexplore.experiment.maps import check_maps, run_map_trial
from genexplore.mission import TrialLog, run_trial


def trial_dir(out: str | Path, reward: str, trial: int) -> Path:
    return Path(out) / "trials" / reward / str(trial)


def is_finished(out: str | Path, reward: str, trial: int) -> bool:
    return (trial_dir(out, reward, trial) / "log.json").is_file()


def run_one_trial(config: ExperimentConfig, reward: str, trial: int, predictor: Any = None) -> TrialLog:
    """Trial ``trial`` of ``reward``: the town of seed (seed, trial) (or the map file
    ``maps[trial]``), the trial's own generator."""
    from genexplore.world.town import town_from_seed

    rng = np.random.default_rng(np.random.SeedSequence([int(config.seed), int(trial)]))
    mission = config.mission_for(reward, trial)
    sampler = load_sampler(mission.sampler) if mission.sampler else None
    if config.maps:
        return run_map_trial(config, reward, trial, rng, predictor, sampler)
    town = town_from_seed((int(config.seed), int(trial)), config.town)
    return run_trial(town, mission, rng, predictor=predictor, sampler=sampler)


# -- workers ------------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _load_predictor(name: str) -> Any:
    """The predictor of this process (loaded once per process and name)."""
    if _WORKER.get("name") != name:
        from genexplore.predictors import load_predictor

        _WORKER["predictor"] = load_predictor(name)
        _WORKER["name"] = name
    return _WORKER["predictor"]


def load_sampler(name: str) -> Any:
    """The sampler ``name`` (:attr:`MissionConfig.sampler`) of this process, loaded once."""
    samplers = _WORKER.setdefault("samplers", {})
    if name not in samplers:
        from genexplore.predictors import load_predictor

        samplers[name] = load_predictor(name)
    return samplers[name]


def preload_predictor(name: str) -> None:
    """Load the predictor ``name`` into this process now, before any trial or folder is
    written, so that a missing checkpoint fails at once; trials run in this process reuse it."""
    from genexplore.predictors import load_predictor

    _WORKER["predictor"] = load_predictor(name)
    _WORKER["name"] = name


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

        stored = read_json_file(path, "experiment config (remove it or use another output folder)")
        if stored != wanted:
            diffs = config_differences(stored.get("config", {}) if isinstance(stored, dict) else {}, wanted["config"])
            raise InputError(resume_refused(f"the experiment in {out}", diffs,
                                            "use another output folder or the same options"))
        return
    if (out / "trials").exists():
        raise InputError(f"{out} has trials but no experiment.json; use another output folder")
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
        raise NotADirectoryError(f"output folder {out} exists and is not a folder")
    if config.maps:
        check_maps(config)
    preload_predictor(config.mission.predictor)  # fails early if missing
    out.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(out / ".lock", f"experiment folder {out}"):
        _check_or_write_config(out, config)
        _remove_stale_trial_folders(out)
        remove_atomic_leftovers(out)  # a figure or table half-written by a killed run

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
    from genexplore.experiment.tables import threshold_table
    from genexplore.experiment.uncertainty import write_uncertainty

    out = Path(out)
    logs = load_logs(out, config)
    outputs = [out / "experiment.json"]
    outputs.append(figs.results_figure(logs, out / "results.png"))
    outputs += threshold_table(logs, out / "thresholds.csv", out / "thresholds.md")
    outputs += write_uncertainty(logs, out)
    snap_log = _pick_log(logs, config, prefer=("generative",), need="snapshots")
    if snap_log is not None:
        outputs.append(figs.entropy_figure(snap_log, out / "figure_entropy.png"))
    anim = _pick_log(logs, config, prefer=(config.animate_reward,), need="frames")
    if anim is not None:
        outputs.append(figs.animation(anim, out / "animation.gif"))
    return outputs


def _pick_log(logs: dict[str, list[TrialLog]], config: ExperimentConfig, prefer: tuple,
              need: str) -> TrialLog | None:
    order = [r for r in prefer if r in logs] + [r for r in config.rewards if r not in prefer]
    for reward in order:
        for log in logs.get(reward, []):
            if getattr(log, need):
                return log
    return None
