"""``genexplore.cli.main``: exit codes a command chooses come back unchanged."""

from __future__ import annotations

import click
import pytest
import typer

import genexplore.cli as cli


@pytest.fixture
def tiny_app(monkeypatch):
    """Replace the real app by one whose commands exit with a chosen code."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)

    @app.command()
    def typer_exit(code: int):
        raise typer.Exit(code)

    @app.command()
    def click_exit(code: int):
        raise click.exceptions.Exit(code)

    @app.command()
    def ctx_exit(ctx: typer.Context, code: int):
        ctx.exit(code)

    @app.command()
    def fine():
        typer.echo("ok")

    monkeypatch.setattr(cli, "app", app)
    return app


@pytest.mark.parametrize("cmd", ["typer-exit", "click-exit", "ctx-exit"])
@pytest.mark.parametrize("code", [0, 1, 3])
def test_exit_code_of_a_command_is_kept(tiny_app, cmd, code):
    # click (standalone_mode=False) returns the code of an Exit rather than raising it; main
    # used to drop that return value and report 0
    assert cli.main([cmd, str(code)]) == code


def test_normal_command_exits_0(tiny_app, capsys):
    assert cli.main(["fine"]) == 0
    assert capsys.readouterr().out.strip() == "ok"


def test_real_app_help_exits_0(capsys):
    assert cli.main(["--help"]) == 0
    assert "dataset" in capsys.readouterr().out
