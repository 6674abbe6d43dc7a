"""``genexplore dataset``: generate, inspect and animate the snapshot data set.

* ``generate`` writes (or resumes) a Zarr store of maps and exploration snapshots
  (:mod:`genexplore.datagen.generate`, schema in :mod:`genexplore.datagen.store.schema`);
* ``info`` summarises a store;
* ``verify`` checks every finished map of a store against its checksums: one line per damaged
  map (or chunk of the small per-map arrays) on stdout, then, like every damaged file, one
  error line and exit code 2; exit 0 when the store is whole.  ``generate`` with the same
  options regenerates what ``verify`` reports;
* ``rollout-gif`` writes one exploration rollout as an animated GIF.

What a store's reader warns about (:class:`~genexplore.datagen.store.files.StoreWarning`: a
store without metadata checksums, unfinished maps left out) is printed by these commands and by
``predictor train``/``evaluate`` as one ``warning: ...`` line on stderr, each message once
(:func:`store_warnings_as_lines`).
"""

from __future__ import annotations

import contextlib
import json
import warnings
from pathlib import Path
from typing import Optional

import typer

from genexplore.core.errors import DataError, InputError
from genexplore.datagen.defaults import (
    DEFAULT_SEED,
    DEFAULT_TEST_MAPS,
    DEFAULT_TEST_ROLLOUTS,
    DEFAULT_TRAIN_MAPS,
    DEFAULT_TRAIN_ROLLOUTS,
)

app = typer.Typer(
    help="Generate and inspect the snapshot data set (maps + exploration snapshots).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@contextlib.contextmanager
def store_warnings_as_lines():
    """Within the block, print each store warning once as one ``warning: ...`` line on
    stderr (Python's own form spends two lines on a file name and a source line)."""
    from genexplore.datagen.store.files import StoreWarning

    seen: set[str] = set()
    with warnings.catch_warnings():
        warnings.simplefilter("always", StoreWarning)
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if not issubclass(category, StoreWarning):
                return shown(message, category, filename, lineno, file, line)
            text = " ".join(str(message).split())
            if text not in seen:
                seen.add(text)
                typer.echo(f"warning: {text}", err=True)

        warnings.showwarning = show
        yield


def _load_config_file(path: Path):
    """A DatasetConfig from a JSON or YAML file (a bare config or ``{"config": {...}}``).

    The file is read with :func:`genexplore.world.mapio.read_yaml_file` (regular UTF-8 files of a
    bounded size only, no YAML aliases: a few hundred bytes of nested anchors would otherwise
    fill the memory), and every refused field names the file, so that e.g. a 1e6 m town says
    which file asked for it.
    """
    from genexplore.core.config import from_dict
    from genexplore.core.fileio import read_json_file
    from genexplore.datagen.generate import DatasetConfig
    from genexplore.world.mapio import read_yaml_file

    path = Path(path)
    if path.suffix.lower() == ".json":  # YAML 1.1 would read JSON's 5e-1 as a string
        data = read_json_file(path, "--config file")
    else:
        data = read_yaml_file(path, "--config file")
    if isinstance(data, dict) and isinstance(data.get("config"), dict):
        data = data["config"]
    if not isinstance(data, dict):
        raise InputError(f"--config file {path} must hold a mapping of DatasetConfig fields")
    try:
        return from_dict(DatasetConfig, data)
    except InputError as exc:
        raise InputError(f"--config file {path}: {exc}") from None


def resolve_config(
    *,
    config_file: Path | None = None,
    paper_scale: bool = False,
    seed: int | None = None,
    train_maps: int | None = None,
    test_maps: int | None = None,
    train_rollouts: int | None = None,
    test_rollouts: int | None = None,
    floorplan_fraction: float | None = None,
):
    """The DatasetConfig the options describe: a base (file, paper preset or default) plus
    the options given explicitly."""
    from dataclasses import replace

    from genexplore.datagen.generate import DatasetConfig

    if config_file is not None and paper_scale:
        raise InputError("give either --config or --paper-scale, not both")
    if config_file is not None:
        cfg = _load_config_file(config_file)
    elif paper_scale:
        cfg = DatasetConfig.paper_scale()
    else:
        cfg = DatasetConfig()
    if seed is not None:
        cfg = replace(cfg, seed=seed)
    if floorplan_fraction is not None:
        try:
            cfg = replace(cfg, floorplan_fraction=floorplan_fraction)
        except InputError as exc:
            raise InputError(f"--floorplan-fraction: {exc}") from None
    for split, field, value in (("train", "n_maps", train_maps), ("test", "n_maps", test_maps),
                                ("train", "n_rollouts", train_rollouts),
                                ("test", "n_rollouts", test_rollouts)):
        if value is None:
            continue
        names = [s.name for s in cfg.splits]
        if split not in names:
            raise InputError(f"--{split}-{field.removeprefix('n_')} given but the config has no "
                             f"{split!r} split (splits: {', '.join(names)})")
        cfg = cfg.with_split(split, **{field: value})
    return cfg


# the sizes of the default data set (genexplore.datagen.defaults, which DatasetConfig uses too:
# genexplore.datagen.generate itself loads numba); a --config file or --paper-scale brings its own
_BASE_NOTE = "; --config and --paper-scale bring their own"


@app.command("generate")
def generate(
    out: Path = typer.Option(..., "--out", help="Zarr store to write (resumed if it exists)."),
    config: Optional[Path] = typer.Option(
        None, "--config", help="DatasetConfig as JSON/YAML (town, bounce, lidar, splits)."),
    paper_scale: bool = typer.Option(
        False, "--paper-scale",
        help="Paper preset: 2000 train maps x 10 rollouts x 9 levels, 2000 test x 3 x 5."),
    train_maps: Optional[int] = typer.Option(
        None, "--train-maps", help=f"Training maps (default {DEFAULT_TRAIN_MAPS}{_BASE_NOTE})."),
    test_maps: Optional[int] = typer.Option(
        None, "--test-maps", help=f"Test maps (default {DEFAULT_TEST_MAPS}{_BASE_NOTE})."),
    train_rollouts: Optional[int] = typer.Option(
        None, "--train-rollouts",
        help=f"Rollouts per training map (default {DEFAULT_TRAIN_ROLLOUTS}{_BASE_NOTE})."),
    test_rollouts: Optional[int] = typer.Option(
        None, "--test-rollouts", help=f"Rollouts per test map (default {DEFAULT_TEST_ROLLOUTS}{_BASE_NOTE})."),
    seed: Optional[int] = typer.Option(
        None, "--seed", help=f"Data set seed (default {DEFAULT_SEED}; a --config file may set its own)."),
    floorplan_fraction: Optional[float] = typer.Option(
        None, "--floorplan-fraction",
        help="Share of maps that are procedural floor plans instead of towns, 0-1 (default 0: "
        "towns only, the paper's data; 1: floor plans only)."),
    workers: Optional[int] = typer.Option(
        None, "--workers", help="Local processes (default: all CPUs; 1 = in this process) "
        "or Ray tasks in flight."),
    backend: str = typer.Option("local", "--backend", help="local or ray."),
    ray_address: Optional[str] = typer.Option(
        None, "--ray-address",
        help="Ray address for ray.init (auto, host:6379; default: a new local Ray)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
) -> None:
    """Generate the data set into a Zarr store; rerun the same command to resume."""
    from genexplore.datagen.generate import generate_dataset

    cfg = resolve_config(config_file=config, paper_scale=paper_scale, seed=seed,
                         train_maps=train_maps, test_maps=test_maps,
                         train_rollouts=train_rollouts, test_rollouts=test_rollouts,
                         floorplan_fraction=floorplan_fraction)
    with store_warnings_as_lines():
        result = generate_dataset(cfg, out, workers=workers, backend=backend,
                                  ray_address=ray_address, progress=progress)
    for line in result.repaired:
        typer.echo(f"regenerated: {line}", err=True)
    typer.echo(
        f"{out}: wrote {result.maps_written} map(s), {result.snapshots_written} snapshot(s) in "
        f"{result.elapsed_s:.1f} s ({result.snapshots_per_s:.1f} snapshots/s); "
        f"{result.maps_skipped} map(s) were already done"
    )


def _human_bytes(n: int) -> str:
    size = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.1f} {unit}" if unit != "B" else f"{int(size)} B"
        size /= 1024
    return f"{size:.1f} GiB"  # pragma: no cover


@app.command("info")
def info(
    path: Path = typer.Argument(..., help="Data set store."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Summarise a data set store: versions, done maps, snapshots per split and level, size."""
    from genexplore.datagen.store import SnapshotStore

    with store_warnings_as_lines():
        s = SnapshotStore.open(path).summary()
    if as_json:
        typer.echo(json.dumps(s, indent=2, default=str))
        return
    typer.echo(f"{s['path']}  format {s['format']}  town {s['town_version']}  seed {s['seed']}  "
               f"({s['created_by']})  {_human_bytes(s['size_bytes'])} on disk")
    for name, sp in s["splits"].items():
        h, w = sp["shape"]
        typer.echo(f"{name}: {sp['done_maps']}/{sp['n_maps']} maps done, {sp['n_rollouts']} "
                   f"rollouts, {h}x{w} cells, {sp['snapshots']} snapshots")
        for lv in sp["levels"]:
            mean = lv["mean_coverage"]
            cov = "-" if mean != mean else f"{mean:.3f}"
            typer.echo(f"  level {lv['level']:.2f}: {lv['snapshots']} snapshots "
                       f"(mean coverage {cov}, {lv['missing']} not reached)")


@app.command("verify")
def verify(
    path: Path = typer.Argument(..., help="Data set store."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
) -> None:
    """Check every finished map against its checksums; exit 2 if any is damaged."""
    from genexplore.datagen.store import SnapshotStore

    with store_warnings_as_lines():
        store = SnapshotStore.open(path)
    damage = store.verify(progress=progress)
    for d in damage:
        typer.echo(d.describe(store.path))
    if damage:
        raise DataError(f"dataset store {store.path}: {len(damage)} damaged part(s); rerun "
                        "`genexplore dataset generate` with the same options to regenerate them")
    done = sum(int(store.done(s).sum()) for s in store.splits)
    typer.echo(f"{store.path}: all {done} finished map(s) match their checksums")


@app.command("rollout-gif")
def rollout_gif_cmd(
    seed: int = typer.Option(0, "--seed", help="Seed of the town and of the rollout."),
    out: Path = typer.Option(..., "--out", help="GIF file to write."),
    config: Optional[Path] = typer.Option(
        None, "--config", help="DatasetConfig JSON/YAML whose town/bounce/lidar models to use."),
    frame_every: int = typer.Option(4, "--frame-every", help="Simulation steps per frame."),
    fps: float = typer.Option(10.0, "--fps", help="Frames per second."),
    scale: int = typer.Option(2, "--scale", help="Pixels per cell."),
) -> None:
    """Explore one generated town with the data-generation robots and write it as a GIF."""
    from genexplore.datagen.generate import rollout_gif

    cfg = resolve_config(config_file=config)
    path = rollout_gif(cfg, seed, out, frame_every=frame_every, fps=fps, scale=scale)
    typer.echo(f"wrote {path}")
