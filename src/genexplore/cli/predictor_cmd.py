"""``genexplore predictor``: train, evaluate and list the map predictors.

Examples::

    genexplore predictor train --model lama --data data/train.zarr --out runs/lama --steps 3000 --bf16
    genexplore predictor train --model lama --data data/train.zarr --out runs/lama --steps 6000  # resumes
    genexplore predictor evaluate --data data/test.zarr --models prior,lama,runs/lama/final --out eval/
    genexplore predictor export --run runs/lama --out ckpt/lama   # a run still training
    genexplore predictor list

Bad input (an unknown model name, a missing store or checkpoint, a checkpoint of another
model or a damaged one, a bad option value, a run whose loss diverged) raises
:class:`~genexplore.core.errors.InputError` / ``FileNotFoundError``; ``genexplore``'s ``main``
prints it as one line and exits with status 2.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from genexplore.cli.dataset_cmd import store_warnings_as_lines
from genexplore.core.errors import InputError

app = typer.Typer(help="Train, evaluate and list map predictors.", no_args_is_help=True,
                  add_completion=False, pretty_exceptions_enable=False)


#: The families ``train`` trains (``prior`` has no weights).
TRAINABLE = ("lama", "repaint", "ldm", "sd")


def _family_defaults() -> dict[str, tuple[int, tuple[str, ...]]]:
    """Family name -> (its config class's default ``resolution``, its training stages in order),
    for the help texts of ``train``; a family whose module cannot be imported (an optional
    extra missing) is left out.  The family modules and :mod:`genexplore.predictors.train`
    import torch only when a model is built, so reading their classes here keeps
    ``genexplore --help`` free of torch (``tests/test_architecture.py``)."""
    import dataclasses

    from genexplore.predictors.registry import predictor_class

    out = {}
    for name in TRAINABLE:
        try:
            cls = predictor_class(name)
        except ImportError:
            continue
        defaults = {f.name: f.default for f in dataclasses.fields(cls.config_class)}
        # training_stages() names the stages of the class, the same for every instance (no
        # family reads its config there), so it is asked without building a model
        stages = tuple(cls.training_stages(None))
        out[name] = (defaults.get("resolution"), stages)
    return out


def _train_defaults() -> dict:
    """:class:`~genexplore.predictors.train.TrainConfig`'s field defaults."""
    import dataclasses

    from genexplore.predictors.train import TrainConfig

    return {f.name: f.default for f in dataclasses.fields(TrainConfig)}


def _train_help() -> dict[str, str]:
    """The help texts of ``train --resolution``, ``--threads`` and ``--stage``, with the defaults
    the config classes give (a field left at ``None`` means the family's or torch's own)."""
    families = _family_defaults()
    train = _train_defaults()
    resolution = ("Model input size in pixels (default: the family's, "
                  + ", ".join(f"{n} {res}" for n, (res, _) in families.items()) + ").")
    threads = ("torch CPU threads (default: torch's own, OMP_NUM_THREADS or else the CPU cores)."
               if train["threads"] is None else f"torch CPU threads (default {train['threads']}).")
    staged = [f"{n}: {' then '.join(stages)}, one run each (--init-from the previous run's final/)"
              for n, (_, stages) in families.items() if len(stages) > 1]
    stage = ("Training stage of the family (default: its first; " + "; ".join(staged + ["others: one stage"])
             + ")." if train["stage"] is None else f"Training stage of the family (default {train['stage']}).")
    return {"resolution": resolution, "threads": threads, "stage": stage}


TRAIN_HELP = _train_help()


def _parse_options(items: list[str]) -> dict:
    """``KEY=VALUE`` pairs; values are parsed as JSON when they can be (numbers, booleans)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputError(f"--model-option must be KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


@app.command("train")
def train_cmd(
    model: str = typer.Option(..., "--model", help="Family to train (lama, repaint, ldm, sd)."),
    data: Path = typer.Option(..., "--data", help="Snapshot store (genexplore dataset generate)."),
    out: Path = typer.Option(..., "--out",
                             help="Run folder (checkpoint.safetensors, log.csv, final/)."),
    steps: int = typer.Option(5000, "--steps", help="Total optimizer steps (raise to extend)."),
    batch_size: int = typer.Option(8, "--batch-size", help="Snapshots per step."),
    lr: float = typer.Option(1e-3, "--lr", help="Peak AdamW learning rate."),
    warmup_steps: int = typer.Option(100, "--warmup-steps", help="Linear warm-up steps."),
    lr_schedule: str = typer.Option("constant", "--lr-schedule", help="constant or cosine."),
    bf16: bool = typer.Option(False, "--bf16/--no-bf16", help="bfloat16 autocast."),
    resolution: Optional[int] = typer.Option(None, "--resolution", help=TRAIN_HELP["resolution"]),
    seed: int = typer.Option(0, "--seed", help="Seed of initialisation, data order, noise."),
    resume: bool = typer.Option(True, "--resume/--no-resume",
                                help="Continue from OUT/checkpoint.safetensors if it exists."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda[:n]."),
    threads: Optional[int] = typer.Option(None, "--threads", help=TRAIN_HELP["threads"]),
    checkpoint_every: int = typer.Option(200, "--checkpoint-every", help="Steps per checkpoint."),
    log_every: int = typer.Option(10, "--log-every", help="Steps per log.csv row."),
    ema_decay: float = typer.Option(0.0, "--ema-decay", help="EMA of the weights (0 = off)."),
    large_mask_prob: float = typer.Option(
        0.0, "--large-mask-prob", help="Fraction of samples with LaMa-style synthetic masks."),
    dihedral: bool = typer.Option(True, "--dihedral/--no-dihedral", help="Flip/rotate samples."),
    stage: Optional[str] = typer.Option(None, "--stage", help=TRAIN_HELP["stage"]),
    init_from: Optional[Path] = typer.Option(
        None, "--init-from", help="Start from this checkpoint folder (same family)."),
    model_option: list[str] = typer.Option(
        [], "--model-option", help="Model config field KEY=VALUE (repeatable)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
) -> None:
    """Train a predictor family on a snapshot store (resumable)."""
    from genexplore.predictors.data import DataConfig
    from genexplore.predictors.registry import _resolve_name
    from genexplore.predictors.train import TrainConfig, train

    _resolve_name(model)  # unknown names fail before anything is opened
    if not data.exists():
        raise FileNotFoundError(f"--data: dataset store {data} does not exist")
    overrides = _parse_options(model_option)
    if resolution is not None:
        overrides["resolution"] = resolution
    config = TrainConfig(
        steps=steps, batch_size=batch_size, lr=lr, warmup_steps=warmup_steps,
        lr_schedule=lr_schedule, bf16=bf16, seed=seed, checkpoint_every=checkpoint_every,
        log_every=log_every, device=device, threads=threads, ema_decay=ema_decay, stage=stage,
        progress=progress, data=DataConfig(dihedral=dihedral, large_mask_prob=large_mask_prob),
    )
    with store_warnings_as_lines():
        result = train(model, data, out, config, model_config=overrides or None,
                       init_from=init_from, resume=resume)
    typer.echo(f"{result.final}: {model} after {result.steps} steps "
               f"({result.elapsed_s / 60:.1f} min, final loss {result.final_loss:.4f})")


@app.command("evaluate")
def evaluate_cmd(
    data: Path = typer.Option(..., "--data", help="Snapshot store with a test split."),
    models: str = typer.Option(..., "--models",
                               help="Comma-separated names (prior, lama, default) or folders."),
    out: Path = typer.Option(..., "--out", help="Output folder (results.md/.csv, comparison.png)."),
    levels: str = typer.Option("0.2,0.35,0.5,0.65,0.8", "--levels", help="Coverage levels."),
    max_per_level: Optional[int] = typer.Option(None, "--max-per-level",
                                                help="At most this many snapshots per level."),
    threads: int = typer.Option(2, "--threads", help="torch CPU threads."),
    samples: int = typer.Option(1, "--samples", min=1, max=256,
                                help="Samples per prediction, K (1-256, default 1): the main "
                                     "columns score their mean, the per-sample columns each "
                                     "sample."),
    split: str = typer.Option("test", "--split", help="Store split to evaluate on."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of subsets and sampling."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
    fid: Optional[bool] = typer.Option(
        None, "--fid/--no-fid",
        help="FID per level (default: when the metrics extra is installed, else the columns "
             "say 'not installed'); --no-fid skips the Inception pass."),
    fid_of: str = typer.Option(
        "mean", "--fid-of",
        help="What FID scores: 'mean' (the thresholded mean of the K samples, the default) or "
             "'sample' (the first sample of each snapshot, as the paper scores a generative "
             "model)."),
) -> None:
    """Evaluate predictors on held-out snapshots; write tables, CSV and the comparison figure.

    results.csv / results.md: accuracy, IoU, F1, unseen-building recall, completion, ECE,
    time and FID of the thresholded mean of the K samples; then per-sample columns:
    iou_sample (each sample thresholded on its own), unseen_recall_any / unseen_recall_sample
    (wholly unseen buildings with >= half their cells occupied by any sample / by one sample
    on average), unseen_precision_sample and n_drawn_unseen (occupied components drawn away
    from every observed cell, and the share of them on a true building), diversity (mean
    pairwise disagreement of the samples on unknown cells; n/a for K = 1 or a deterministic
    model), occupied_share_sample / occupied_share_truth.
    """
    from genexplore.predictors.evaluate import evaluate

    specs = [m.strip() for m in models.split(",") if m.strip()]
    if not specs:
        raise InputError("--models must name at least one model")
    try:
        level_values = tuple(float(v) for v in levels.split(",") if v.strip())
    except ValueError:
        raise InputError(f"--levels must be comma-separated fractions, got {levels!r}") from None
    if not data.exists():
        raise FileNotFoundError(f"--data: dataset store {data} does not exist")
    with store_warnings_as_lines():
        result = evaluate(data, specs, out, levels=level_values, max_per_level=max_per_level,
                          n_threads=threads, n_samples=samples, split=split, seed=seed,
                          progress=progress, fid=fid, fid_of=fid_of)
    typer.echo(result.markdown_path.read_text())
    typer.echo(f"wrote {result.csv_path}, {result.markdown_path}"
               + (f", {result.figure_path}" if result.figure_path else ""))


@app.command("export")
def export_cmd(
    run: Path = typer.Option(..., "--run",
                             help="Training run folder (holds checkpoint.safetensors)."),
    out: Path = typer.Option(..., "--out", help="Checkpoint folder to write."),
) -> None:
    """Write a loadable checkpoint from a run's latest checkpoint (e.g. while it trains)."""
    from genexplore.predictors.train import export_checkpoint

    typer.echo(f"wrote {export_checkpoint(run, out)}")


@app.command("list")
def list_cmd() -> None:
    """The predictor families, and which have a shipped checkpoint."""
    from genexplore.predictors.registry import (
        DEFAULT_PREDICTOR,
        available_predictors,
        predictor_class,
        shipped_checkpoint,
    )

    for name in available_predictors():  # installed plug-ins included
        if name == "default":
            continue
        try:
            cls = predictor_class(name)
        except ImportError as exc:  # a family whose module is missing or needs an extra
            typer.echo(f"{name:8s} unavailable ({exc})")
            continue
        if not cls.requires_checkpoint:
            status = "no weights needed"
        else:
            ckpt = shipped_checkpoint(name)
            status = f"shipped checkpoint {ckpt}" if ckpt else "no shipped checkpoint (train one)"
        mark = "  (default)" if name == DEFAULT_PREDICTOR else ""
        typer.echo(f"{name:8s} {status}{mark}")
