"""The team-size sweep: one experiment per team size on the same towns (or maps) and seeds.

``run_sweep`` (``genexplore experiment --robots 1,3,5,10``) runs one whole experiment
(:func:`genexplore.experiment.run.run_experiment`) per team size, each the base config with only
``mission.n_robots`` changed, so trial ``i`` explores the same town or map from the same seed
for every size and the sizes pair trial by trial::

    DIR/sweep.json                 the sweep's team sizes and base config
    DIR/robots-<N>/                one whole experiment for team size N
    DIR/team_size.png              time to each threshold against team size (median, IQR)
    DIR/team_size.csv, .md         the same numbers as a table

Everything that could fail is checked before ``sweep.json`` is written: the backend, every
team size on every map, the predictor.  A rerun with other team sizes or another base config
is refused; the same one resumes every sub-experiment (each holds its own lock under the
sweep's).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from genexplore.core.config import check_int, config_differences, resume_refused
from genexplore.core.errors import InputError
from genexplore.core.fileio import atomic_write_text, exclusive_lock, remove_atomic_leftovers
from genexplore.core.parallel import check_backend
from genexplore.experiment.config import SWEEP_FORMAT, ExperimentConfig
from genexplore.experiment.maps import check_maps, load_maps
from genexplore.experiment.run import ExperimentResult, load_logs, preload_predictor, run_experiment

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
        raise NotADirectoryError(f"output folder {out} exists and is not a folder")
    if config.maps:  # every team size must fit every map before the first trial of any
        grids = load_maps(config.maps)
        for c in configs.values():
            check_maps(c, grids)
    preload_predictor(config.mission.predictor)  # fails before sweep.json
    wanted = {"format": SWEEP_FORMAT, "robots": list(configs), "config": config.to_dict()}
    path = out / "sweep.json"
    out.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(out / ".lock", f"sweep folder {out}"):
        remove_atomic_leftovers(out)  # team_size.png / .csv half-written by a killed sweep
        if path.is_file():
            from genexplore.core.fileio import read_json_file

            stored = read_json_file(path, "sweep config (remove it or use another output folder)")
            if stored != wanted:
                diffs = config_differences(stored if isinstance(stored, dict) else {}, wanted)
                raise InputError(resume_refused(f"the team-size sweep in {out}", diffs,
                                                "use another output folder or the same options"))
        elif any(p.name != ".lock" for p in out.iterdir()):
            raise InputError(f"{out} is not empty and holds no sweep.json; use another output folder")
        else:
            atomic_write_text(path, json.dumps(wanted, indent=2, sort_keys=True) + "\n")
        results = {n: run_experiment(c, sweep_dir(out, n), **kwargs) for n, c in configs.items()}
        outputs = write_sweep_outputs(out, configs)
    return SweepResult(out=out, outputs=[path, *outputs], experiments=results)


def write_sweep_outputs(out: str | Path, configs: dict[int, ExperimentConfig]) -> list[Path]:
    """(Re)build ``team_size.png`` and ``team_size.csv/.md`` from every team size's trial logs."""
    from genexplore.experiment.figures import team_size_figure
    from genexplore.experiment.tables import team_size_table

    out = Path(out)
    logs = {n: load_logs(sweep_dir(out, n), c) for n, c in configs.items()}
    return [team_size_figure(logs, out / "team_size.png"),
            *team_size_table(logs, out / "team_size.csv", out / "team_size.md")]
