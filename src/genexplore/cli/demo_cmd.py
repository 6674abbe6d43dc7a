"""``genexplore demo``: the main job of ``make demo``, a short tour of the whole system.

1. generate a town and write it in ROS ``map_server`` format;
2. explore it with the data-generation robots and draw the observed map with their paths,
   plus an animated GIF of the rollout;
3. run a short version of the paper's exploration experiment (every reward, a few trials)
   with the shipped default predictor, and write its figures and threshold table, and a
   replay page (one HTML file) of its animated trial; print the paths and, last, the
   threshold table's headline (the median time to each predicted-map accuracy threshold).

It calls the ``map`` and ``dataset`` commands' functions directly, so every one of their
options is passed here (a default left out would arrive as typer's ``OptionInfo``).  It needs
genexplore's own dependencies only, none of the extras: ``make demo`` installs just those, and
``tests/cli/test_demo_cli.py`` runs the demo with every other installed package hidden.
"""

from __future__ import annotations

import time
from pathlib import Path

import typer


def demo(
    out: Path = typer.Option(Path("out/demo"), "--out", help="Output folder."),
    seed: int = typer.Option(0, "--seed", help="Seed of the town, the rollout and the trials."),
    trials: int = typer.Option(2, "--trials", min=1, help="Trials per reward in the experiment."),
    time_cap_s: float = typer.Option(
        300.0, "--time-cap-s", min=10.0, help="Simulated seconds per exploration trial."),
    predictor: str = typer.Option("default", "--predictor", help="Predictor for the experiment."),
    workers: int = typer.Option(2, "--workers", min=1, help="Parallel trial processes."),
    skip_experiment: bool = typer.Option(
        False, "--skip-experiment", help="Only the town and rollout pictures."),
) -> None:
    """Generate a town, explore it, and run a short exploration experiment."""
    from genexplore.cli.dataset_cmd import rollout_gif_cmd
    from genexplore.cli.map_cmd import generate, show

    t0 = time.perf_counter()
    # Everything is checked before the first file is written, so that a typo (an unknown
    # --predictor) does not leave a half-made demo folder behind after minutes of work.
    config = _check_options(out, seed, trials, time_cap_s, predictor, workers, skip_experiment)
    out.mkdir(parents=True, exist_ok=True)
    typer.echo(f"[1/3] town (seed {seed})")
    map_path = out / "town.yaml"
    generate(seed=seed, out=map_path, kind="town", size_m="100", resolution_m=0.5, image_format="pgm")
    typer.echo("[2/3] data-generation rollout")
    show(path=map_path, out=out / "rollout.png", rollout_seed=seed, coverage=0.5, dpi=110)
    rollout_gif_cmd(seed=seed, out=out / "rollout.gif", config=None, frame_every=8, fps=10.0,
                    scale=2)
    outputs = [map_path, out / "rollout.png", out / "rollout.gif"]
    if not skip_experiment:
        typer.echo(f"[3/3] exploration experiment: 3 rewards x {trials} trials, predictor "
                   f"{predictor!r}, {time_cap_s:.0f} s each")
        outputs += _experiment(out / "experiment", config, workers)
    typer.echo(f"demo finished in {time.perf_counter() - t0:.0f} s; outputs:")
    for path in outputs:
        typer.echo(f"  {path}")
    if not skip_experiment:
        from genexplore.cli.experiment_cmd import echo_headline

        echo_headline(out / "experiment", config)


def _check_options(out: Path, seed: int, trials: int, time_cap_s: float, predictor: str,
                   workers: int, skip_experiment: bool):
    """The experiment's config (``None`` with ``skip_experiment``) once every option is valid;
    :class:`~genexplore.core.errors.InputError` naming the option otherwise."""
    import dataclasses

    from genexplore.core.config import check_int, check_positive
    from genexplore.core.errors import InputError
    from genexplore.experiment.config import ExperimentConfig
    from genexplore.mission import MissionConfig, check_predictor_name

    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    check_int("--seed", seed, 0)
    check_int("--workers", workers, 1)
    if skip_experiment:
        return None
    check_int("--trials", trials, 1)
    check_positive("--time-cap-s", time_cap_s)
    # checked here by name as well: the predictor itself is only loaded for step 3, after
    # minutes of work, and a config need not keep checking names (the loader does)
    check_predictor_name(predictor)
    mission = dataclasses.replace(MissionConfig(predictor=predictor), time_cap_s=time_cap_s)
    return ExperimentConfig(rewards=("constant", "visible", "generative"), trials=trials,
                            seed=seed, mission=mission)


def _experiment(out: Path, config, workers: int) -> list[Path]:
    from genexplore.experiment.run import run_experiment, trial_dir
    from genexplore.interfaces.replay import write_replay

    result = run_experiment(config, out, workers=workers, progress=True)
    # the replay page of the trial that recorded animation frames
    page = write_replay(trial_dir(out, config.animate_reward, config.animate_trial), out / "replay.html")
    typer.echo(f"replay page: {page} (open it in a browser)")
    return list(result.outputs) + [page]
