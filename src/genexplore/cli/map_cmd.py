"""``genexplore map``: generate, convert and draw occupancy maps.

* ``generate`` draws a town (:mod:`genexplore.world.town`) or, with ``--kind floorplan``, an
  indoor floor plan (:mod:`genexplore.world.floorplan`) and writes it in ROS ``map_server``
  format (YAML + PGM/PNG, labels in ``<stem>.labels.npz``) or as ``.npz`` / ``.npy``.  Each kind
  keeps its own defaults: a town is 100 m square at 0.5 m, a floor plan's size is drawn per
  seed (40-90 m x 20-70 m) at 0.1 m; ``--size-m`` fixes the size of either;
* ``convert`` rewrites a map in another format (e.g. a user's ROS map to ``.npz``);
* ``show`` draws a map as a picture, optionally with a data-generation rollout on it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from genexplore.core.errors import InputError

app = typer.Typer(
    help="Generate, convert and draw occupancy maps (ROS map_server YAML, .npz, .npy).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def parse_size_m(text: str) -> tuple[float, float]:
    """``"100"`` -> (100, 100); ``"120x80"`` -> (120, 80) (width along x, height along y)."""
    from genexplore.core.config import check_positive

    parts = text.lower().split("x")
    try:
        values = [check_positive("--size-m", float(p)) for p in parts]
    except ValueError:  # float() or check_positive (an InputError)
        values = []
    if len(values) == 1:
        values = values * 2
    if len(values) != 2:
        raise InputError(f"--size-m must be a positive size such as 100 or 120x80, got {text!r}")
    return (values[0], values[1])


#: What ``map generate --kind`` draws.
MAP_KINDS = ("town", "floorplan")


@app.command()
def generate(
    seed: int = typer.Option(..., "--seed", min=0, help="Map seed (the same seed and options give the same map)."),
    out: Path = typer.Option(..., "--out", help="Output map: .yaml/.yml (map_server), .npz or .npy."),
    kind: str = typer.Option(
        "town", "--kind",
        help="What to generate: 'town' (a curved street with buildings, open ground; the paper's "
        "maps) or 'floorplan' (an indoor plan walled all round: corridors, rooms, halls and "
        "doors, labels per wall segment).",
    ),
    size_m: Optional[str] = typer.Option(
        None, "--size-m",
        help="Map size in metres: 100 or WIDTHxHEIGHT. Default: 100 for a town; for a floor plan "
        "drawn per seed, 40-90 x 20-70.",
    ),
    resolution_m: Optional[float] = typer.Option(
        None, "--resolution-m", help="Cell size in metres. Default: 0.5 for a town, 0.1 for a floor plan."),
    image_format: str = typer.Option("pgm", "--image-format", help="Image of a YAML map: pgm or png."),
) -> None:
    """Generate a town map (paper default: 100 m x 100 m at 0.5 m per cell) or a floor plan."""
    from genexplore.world.mapio import YAML_SUFFIXES, labels_path, save_map

    if kind not in MAP_KINDS:
        raise InputError(f"--kind must be one of {', '.join(MAP_KINDS)}, got {kind!r}")
    size = None if size_m is None else parse_size_m(size_m)
    if kind == "town":
        from genexplore.world.town import TownConfig, town_from_seed

        config = TownConfig(size_m=size or (100.0, 100.0), resolution_m=0.5 if resolution_m is None else resolution_m)
        world = town_from_seed(seed, config)
        summary = f"{world.n_buildings} buildings"
    else:
        from genexplore.world.floorplan import FloorPlanConfig, floorplan_from_seed

        fields: dict = {} if resolution_m is None else {"resolution_m": resolution_m}
        if size is not None:
            fields.update(width_m=(size[0], size[0]), height_m=(size[1], size[1]))
        world = floorplan_from_seed(seed, FloorPlanConfig(**fields))
        summary = (f"{world.count('room')} rooms, {world.count('hall')} halls, "
                   f"{len(world.doors)} doors")
    extra = {} if out.suffix.lower() == ".npy" else {"labels": world.labels, "metadata": world.metadata()}
    save_map(out, world.grid, image_format=image_format, **extra)
    h, w = world.grid.shape
    typer.echo(f"wrote {out} ({w} x {h} cells, {summary}, {world.version}, seed {seed})")
    if out.suffix.lower() in YAML_SUFFIXES:
        typer.echo(f"  image {out.with_suffix('.' + image_format)}, labels {labels_path(out)}")


@app.command()
def convert(
    src: Path = typer.Argument(..., help="Input map (.yaml/.yml, .npz, .npy)."),
    out: Path = typer.Option(..., "--out", help="Output map (.yaml/.yml, .npz, .npy)."),
    image_format: str = typer.Option("pgm", "--image-format", help="Image of a YAML map: pgm or png."),
) -> None:
    """Rewrite a map in another format (labels and metadata kept where the format allows)."""
    from genexplore.world.mapio import load_map_bundle, save_map

    bundle = load_map_bundle(src)
    extra = {} if out.suffix.lower() == ".npy" else {"labels": bundle.labels, "metadata": bundle.metadata}
    save_map(out, bundle.grid, image_format=image_format, **extra)
    typer.echo(f"wrote {out}")


def _title(path: Path, metadata: dict) -> str:
    title = path.name
    if metadata.get("version"):
        title += f" ({metadata['version']}, seed {metadata.get('seed')})"
    return title


@app.command()
def show(
    path: Path = typer.Argument(..., help="Map to draw (.yaml/.yml, .npz, .npy)."),
    out: Path = typer.Option(..., "--out", help="Picture to write (.png, .pdf, .svg)."),
    rollout_seed: Optional[int] = typer.Option(
        None, "--rollout-seed", min=0,
        help="Also run a data-generation rollout (three bounce-walk robots with lidar) with this "
        "seed and draw the observed map with the robot paths. Unknown map cells count as "
        "obstacles for the robots.",
    ),
    coverage: float = typer.Option(
        0.5, "--coverage", min=0.01, max=0.99,
        help="With --rollout-seed: stop the rollout when this fraction of the map is observed.",
    ),
    dpi: int = typer.Option(120, "--dpi", min=20, max=600, help="Picture resolution."),
) -> None:
    """Draw a map: unknown gray, free white, occupied black, north up."""
    import numpy as np

    from genexplore.world.grid import OCCUPIED, UNKNOWN
    from genexplore.world.mapio import load_map_bundle
    from genexplore.world.viz import draw_grid, draw_paths, new_figure, save_figure

    bundle = load_map_bundle(path)
    grid = bundle.grid
    if rollout_seed is None:
        fig, ax = new_figure(size_in=(5.5, 5.5))
        draw_grid(ax, grid, title=_title(path, bundle.metadata))
        save_figure(fig, out, dpi=dpi)
        typer.echo(f"wrote {out}")
        return

    from genexplore.datagen.robots import run_rollout

    truth = grid.with_cells(np.where(grid.cells == UNKNOWN, OCCUPIED, grid.cells).astype(np.uint8))
    try:
        rollout = run_rollout(truth, (coverage,), np.random.default_rng(rollout_seed))
    except InputError as exc:  # the map does not suit the robots: say which map
        raise InputError(f"map file {path}: {exc}") from None
    if not rollout.snapshots:
        raise InputError(
            f"rollout seed {rollout_seed} did not reach {coverage:.0%} coverage of {path} "
            f"(reached {rollout.final_coverage:.0%})"
        )
    snap = rollout.snapshots[0]
    paths = [rollout.paths_m[i, : snap.step + 1] for i in range(rollout.paths_m.shape[0])]
    observed = grid.with_cells(snap.cells)
    fig, axes = new_figure(1, 2, size_in=(11.0, 5.5))
    draw_grid(axes[0], truth, title=_title(path, bundle.metadata))
    draw_paths(axes[0], paths, truth)
    draw_grid(axes[1], observed, title=(
        f"observed {snap.coverage:.0%} at t = {snap.time_s:.0f} s (rollout seed {rollout_seed})"))
    draw_paths(axes[1], paths, observed)
    axes[1].legend(loc="upper right", fontsize=7)
    save_figure(fig, out, dpi=dpi)
    typer.echo(f"wrote {out} (coverage {snap.coverage:.1%} after {snap.time_s:.1f} s)")
