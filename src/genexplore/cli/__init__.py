"""The ``genexplore`` command line.

Each concept has its own command group in its own module (``map``, ``dataset``,
``predictor``, ``experiment``); :func:`main` wires them together and turns the errors users
cause (bad files, bad options, missing checkpoints) into one line on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import sys

import click
import typer

from genexplore.core.errors import InputError

# typer >= 0.29 vendors its own click; catch both families of exceptions.
try:  # pragma: no cover - depends on the installed typer
    from typer._click.exceptions import ClickException as _TyperClickException
    from typer.exceptions import Abort as _TyperAbort
    from typer.exceptions import Exit as _TyperExit
except ImportError:  # pragma: no cover
    _TyperClickException = click.ClickException
    _TyperAbort = click.exceptions.Abort
    _TyperExit = click.exceptions.Exit

_EXIT = (click.exceptions.Exit, _TyperExit)
_ABORT = (click.exceptions.Abort, _TyperAbort)
_CLICK_ERRORS = (click.ClickException, _TyperClickException)

app = typer.Typer(
    name="genexplore",
    help="Multi-robot exploration with generative map prediction and generative entropy.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# (module, attribute, command-group name); a module that does not exist yet is skipped so the
# CLI stays usable while the project grows.
_GROUPS = [
    ("genexplore.cli.map_cmd", "app", "map"),
    ("genexplore.cli.dataset_cmd", "app", "dataset"),
    ("genexplore.cli.predictor_cmd", "app", "predictor"),
    ("genexplore.cli.experiment_cmd", "experiment", "experiment"),
    ("genexplore.cli.export_cmd", "app", "export"),
]
_COMMANDS = [
    ("genexplore.cli.demo_cmd", "demo"),
    ("genexplore.cli.replay_cmd", "replay"),
    ("genexplore.cli.explore_cmd", "explore"),
]

for _module, _attr, _name in _GROUPS:
    try:
        _mod = importlib.import_module(_module)
    except ModuleNotFoundError as exc:  # pragma: no cover - only while a group is missing
        if exc.name != _module:
            raise
        continue
    _sub = getattr(_mod, _attr)
    if isinstance(_sub, typer.Typer):
        app.add_typer(_sub, name=_name)
    else:  # a plain command function
        app.command(name=_name)(_sub)

for _module, _name in _COMMANDS:
    try:
        _mod = importlib.import_module(_module)
    except ModuleNotFoundError as exc:  # pragma: no cover
        if exc.name != _module:
            raise
        continue
    app.command(name=_name)(getattr(_mod, _name))


# Only these are the user's doing.  Any other exception (a ValueError or KeyError from deep
# inside numpy or from our own code) is a bug and keeps its traceback.
_USER_ERRORS = (InputError, FileNotFoundError, FileExistsError, IsADirectoryError,
                NotADirectoryError, PermissionError)


def _one_line(text: str) -> str:
    text = " ".join(str(text).split())
    return text or "invalid input"


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, mapping user errors to one line and exit code 2."""
    from genexplore.core.parallel import steady_heap

    steady_heap()  # large blocks from the heap, not fresh pages per prediction
    try:
        # With standalone_mode=False click does not raise the ``Exit`` a command raises
        # (``typer.Exit(1)``, ``ctx.exit(1)``): it catches it and *returns* its exit code, so
        # that return value is the command's status and must not be dropped.
        rc = app(args=argv, standalone_mode=False)
    except _EXIT as exc:
        return int(getattr(exc, "exit_code", 0) or 0)
    except _ABORT:
        click.echo("error: aborted", err=True)
        return 130
    except _CLICK_ERRORS as exc:
        # an option-parser error: one line, like every other user error (click's own form
        # spends three lines on the usage and a hint)
        ctx = getattr(exc, "ctx", None)
        where = f"{ctx.command_path}: " if ctx is not None and getattr(ctx, "command_path", None) else ""
        click.echo(f"error: {where}{_one_line(exc.format_message())}", err=True)
        return int(getattr(exc, "exit_code", 2) or 2)
    except _USER_ERRORS as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        click.echo(f"error: {msg}", err=True)
        return 2
    return rc if isinstance(rc, int) and not isinstance(rc, bool) else 0


def entry() -> None:  # pragma: no cover - console script shim
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
