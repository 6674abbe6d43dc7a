"""``genexplore replay RUN_DIR --out replay.html``: a trial log as one self-contained page
(see :mod:`genexplore.interfaces.replay`) to scrub through in a browser."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def replay(
    run_dir: Path = typer.Argument(..., help="Trial log folder (log.json, series.parquet, arrays.npz)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output .html file (default RUN_DIR/replay.html)."),
) -> None:
    """Write a replay page: time slider, map layers, paths, tasks and curves in one HTML file."""
    from genexplore.core.errors import InputError
    from genexplore.interfaces.replay import write_replay

    if out is not None and str(out) in ("", "."):  # the command line turns --out '' into '.'
        raise InputError("--out: the name is empty (or '.', the current folder); name the .html file to write")
    path = write_replay(run_dir, out if out is not None else run_dir / "replay.html")
    typer.echo(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
