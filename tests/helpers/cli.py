"""Running ``genexplore`` in-process in a test, and reading its one-line errors."""

from __future__ import annotations

from typing import Any


def run_cli(capsys: Any, *argv: Any) -> tuple[int, str, str]:
    """``(exit code, stdout, stderr)`` of ``genexplore *argv`` (each argument through ``str``),
    run in this process with pytest's ``capsys`` capturing its output."""
    from genexplore.cli import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    """The one non-blank line of ``err`` (fails the test when there are more or none)."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


def option_help(*command: str) -> dict[str, str]:
    """Each option's help text of ``genexplore COMMAND...`` (e.g. ``"predictor", "train"``), as
    ``--help`` prints it (unwrapped)."""
    import typer

    from genexplore.cli import app

    cmd = typer.main.get_command(app)
    for name in command:
        cmd = cmd.commands[name]
    return {opt: p.help for p in cmd.params for opt in p.opts if opt.startswith("--")}
