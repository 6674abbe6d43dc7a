"""``genexplore experiment``: the paper's exploration experiment (rewards x trials).

Runs every reward setting on the same towns and robot starts, in parallel, resumable (a rerun
into the same ``--out`` skips finished trials and refuses a different config), and writes the
results figure, the threshold table, the entropy figure and an animation into ``--out``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from genexplore.errors import InputError

def parse_rewards(text: str) -> tuple[str, ...]:
    """``--rewards``: comma-separated reward settings (every reward registered in
    :mod:`genexplore.rewards`, and ``generative-paper``)."""
    from genexplore.mission import available_settings

    allowed = available_settings()
    names = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [n for n in names if n not in allowed]
    if not names or bad:
        raise InputError(
            f"--rewards must be a comma-separated list of {', '.join(allowed)}, got {text!r}"
        )
    return names


def experiment(
    out: Path = typer.Option(..., "--out", help="Output folder (trials, figures, tables)."),
    rewards: str = typer.Option("constant,visible,generative", "--rewards",
                                help="Comma-separated reward settings: constant, visible, generative "
                                     "(this project's method), generative-paper (the paper's literal "
                                     "belief and task set), or any registered reward."),
    entropy: Optional[str] = typer.Option(None, "--entropy",
                                          help="Uncertainty signal of the generative setting: paper, predictive, "
                                               "stream (default), samples, oracle (a ground-truth upper bound)."),
    trials: int = typer.Option(10, "--trials", help="Trials per reward (the same towns for every reward)."),
    predictor: str = typer.Option("default", "--predictor",
                                  help="Predictor name (prior, lama, repaint, ldm, sd, default) or checkpoint folder."),
    seed: int = typer.Option(0, "--seed", help="Base seed: trial i uses town seed (seed, i)."),
    speed_mps: Optional[float] = typer.Option(None, "--speed-mps", help="Robot speed (default: MissionConfig's)."),
    time_cap_s: Optional[float] = typer.Option(None, "--time-cap-s", help="Simulated seconds per trial."),
    dt_s: Optional[float] = typer.Option(None, "--dt-s", help="Simulation time step (s)."),
    n_samples: Optional[int] = typer.Option(None, "--n-samples", help="Predicted samples per prediction step."),
    size_m: Optional[float] = typer.Option(None, "--size-m", help="Square town side (m); default 100."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Parallel processes / Ray tasks (default: CPU count)."),
    backend: str = typer.Option("local", "--backend", help="local (processes) or ray."),
    address: Optional[str] = typer.Option(None, "--address", help="Ray cluster address (with --backend ray)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    mcap: bool = typer.Option(False, "--mcap", help="Also write trial.mcap (a ROS 2 recording) into "
                                                    "each trial folder that lacks one."),
) -> None:
    """Run the exploration experiment: reward settings x trials (resumable).

    Runs (or resumes) every reward on the same towns and robot starts, then lists the
    outputs it wrote."""
    import dataclasses

    from genexplore.experiment import ExperimentConfig, run_experiment
    from genexplore.parallel import check_backend
    from genexplore.mission import MissionConfig
    from genexplore.town import TownConfig

    check_backend(backend, workers, address)
    names = parse_rewards(rewards)
    overrides = {k: v for k, v in (("speed_mps", speed_mps), ("time_cap_s", time_cap_s), ("dt_s", dt_s),
                                   ("n_samples", n_samples)) if v is not None}
    if entropy is not None:
        from genexplore.entropy import available_signals
        from genexplore.config import check_choice

        check_choice("--entropy", entropy, available_signals())
        overrides["entropy"] = dataclasses.replace(MissionConfig().entropy, signal=entropy)
    mission = dataclasses.replace(MissionConfig(predictor=predictor), **overrides)
    town = TownConfig() if size_m is None else TownConfig(size_m=(size_m, size_m))
    config = ExperimentConfig(
        rewards=names, trials=trials, seed=seed, mission=mission, town=town)
    result = run_experiment(config, out, workers=workers, backend=backend, address=address, progress=progress)
    typer.echo(f"trials: {len(result.computed)} run, {len(result.skipped)} already finished")
    if mcap:
        from genexplore.experiment import trial_dir
        from genexplore.mcap_export import export_mcap

        written = 0
        for name in names:
            for i in range(trials):
                folder = trial_dir(result.out, name, i)
                if (folder / "log.json").is_file() and not (folder / "trial.mcap").is_file():
                    export_mcap(folder, folder / "trial.mcap")
                    written += 1
        typer.echo(f"trial.mcap: {written} written")
    typer.echo(f"outputs in {result.out}:")
    for path in result.outputs:
        typer.echo(f"  {path}")
