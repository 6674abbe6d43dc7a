"""``genexplore export``: a trial log in other tools' formats.

``export mcap RUN_DIR --out trial.mcap`` writes a ROS 2 recording (see
:mod:`genexplore.interfaces.mcap` for its topics) that Foxglove or ``ros2 bag`` open directly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(help="Export a trial log (a folder with log.json) to other tools' formats.",
                  no_args_is_help=True)


@app.command("mcap")
def mcap_cmd(
    run_dir: Path = typer.Argument(..., help="Trial log folder (log.json, series.parquet, arrays.npz)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output .mcap file (default RUN_DIR/trial.mcap)."),
) -> None:
    """Write the trial as a ROS 2 MCAP recording (maps, poses, paths, tasks, tf; simulated time)."""
    from genexplore.interfaces.mcap import export_mcap

    path = export_mcap(run_dir, out if out is not None else run_dir / "trial.mcap")
    typer.echo(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
