"""The paper's exploration experiment: reward settings x trials, resumable, in parallel.

``run_experiment`` runs every reward setting on the same trials: trial ``i`` explores the town
of seed ``(seed, i)`` (:func:`genexplore.town.town_from_seed`) with the trial generator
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

A rerun into the same folder skips finished trials (resume after a kill) and rebuilds the
figures and tables from all trial logs.  A run holds an OS lock on ``DIR/.lock`` while it
writes (:func:`genexplore.fileio.exclusive_lock`), so a second run on the same folder is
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

from genexplore.config import check_choice, check_int, check_positive, from_dict, to_dict
from genexplore.errors import InputError
from genexplore.fileio import atomic_write_text, exclusive_lock
from genexplore.mission import MissionConfig, TrialLog, available_settings, run_trial
from genexplore.parallel import check_backend, run_jobs
from genexplore.town import TownConfig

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
    """

    rewards: tuple[str, ...] = ("constant", "visible", "generative")
    trials: int = 10
    seed: int = 0
    mission: MissionConfig = field(default_factory=MissionConfig)
    town: TownConfig = field(default_factory=TownConfig)
    animate_reward: str | None = None
    animate_trial: int = 0
    frame_period_s: float = 2.5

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

    def jobs(self) -> list[Job]:
        """Every (reward, trial) pair, trial-major so partial results cover all rewards."""
        return [(r, i) for i in range(self.trials) for r in self.rewards]

    def mission_for(self, reward: str, trial: int) -> MissionConfig:
        animate = reward == self.animate_reward and trial == self.animate_trial
        return dataclasses.replace(self.mission.with_setting(reward),
                                   frame_period_s=self.frame_period_s if animate else 0.0)

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ExperimentConfig":
        return from_dict(cls, data)


def trial_dir(out: str | Path, reward: str, trial: int) -> Path:
    return Path(out) / "trials" / reward / str(trial)


def is_finished(out: str | Path, reward: str, trial: int) -> bool:
    return (trial_dir(out, reward, trial) / "log.json").is_file()


def run_one_trial(config: ExperimentConfig, reward: str, trial: int, predictor: Any = None) -> TrialLog:
    """Trial ``trial`` of ``reward``: the town of seed (seed, trial), the trial's own generator."""
    from genexplore.town import town_from_seed

    town = town_from_seed((int(config.seed), int(trial)), config.town)
    rng = np.random.default_rng(np.random.SeedSequence([int(config.seed), int(trial)]))
    return run_trial(town, config.mission_for(reward, trial), rng, predictor=predictor)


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
        from genexplore.fileio import read_json_file

        stored = read_json_file(path, "experiment config (remove it or use another --out)")
        if stored != wanted:
            diffs = _differences(stored.get("config", {}) if isinstance(stored, dict) else {}, wanted["config"])
            raise InputError(
                f"{out} holds an experiment with a different config ({'; '.join(diffs[:4]) or 'format differs'}); "
                f"use another --out or the same options"
            )
        return
    if (out / "trials").exists():
        raise InputError(f"{out} has trials but no experiment.json; use another --out")
    atomic_write_text(path, json.dumps(wanted, indent=2, sort_keys=True) + "\n")


def _differences(stored: Any, wanted: Any, prefix: str = "") -> list[str]:
    if isinstance(stored, dict) and isinstance(wanted, dict):
        out: list[str] = []
        for key in sorted(set(stored) | set(wanted)):
            out += _differences(stored.get(key), wanted.get(key), f"{prefix}{key}.")
        return out
    if stored != wanted:
        return [f"{prefix.rstrip('.')}: stored {stored!r}, asked {wanted!r}"]
    return []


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
    from genexplore import experiment_figures as figs
    from genexplore.uncertainty import write_uncertainty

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


def _pick_log(logs: dict[str, list[TrialLog]], config: ExperimentConfig, prefer: tuple,
              need: str) -> TrialLog | None:
    order = [r for r in prefer if r in logs] + [r for r in config.rewards if r not in prefer]
    for reward in order:
        for log in logs.get(reward, []):
            if getattr(log, need):
                return log
    return None
