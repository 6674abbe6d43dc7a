"""The documentation's code runs: every ```python block of README.md and docs/*.md, and the
names in README.md's diagram of one trial.

Each file's blocks run in order in one namespace (a later block may use what an earlier one
defined, as a reader going down the page would), in a fresh interpreter whose working folder is
a temporary one, so that a block may write files and no block sees this process's registries.
A block opts out only with a first line ``# docs-test: skip (REASON)``, REASON saying why it
cannot run here; a block that would be slow uses tiny settings itself.
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "REPRODUCTION.md", *sorted((ROOT / "docs").glob("*.md"))]
SKIP = re.compile(r"#\s*docs-test:\s*skip\b(.*)")
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(path: Path) -> list[tuple[int, str]]:
    """``(line number of the opening fence, code)`` of each ```python block of ``path``."""
    text = path.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 1, m.group(1)) for m in FENCE.finditer(text)]


def _runner(path: Path, blocks: list[tuple[int, str]]) -> str:
    """A script running ``blocks`` in order in one namespace; a failing block is named by its
    file and line before its traceback."""
    parts = ["import sys, traceback", "namespace = {'__name__': '__main__'}"]
    for line, code in blocks:
        parts.append(f"try:\n    exec(compile({code!r}, {f'{path.name}:{line}'!r}, 'exec'), namespace)\n"
                     f"except BaseException:\n    print('FAILED: the block at {path.name}:{line}', file=sys.stderr)\n"
                     "    traceback.print_exc()\n    sys.exit(1)")
    return "\n".join(parts) + "\n"


def test_the_documented_files_have_examples():
    with_blocks = [p.relative_to(ROOT).as_posix() for p in DOCS if python_blocks(p)]
    assert "README.md" in with_blocks and "docs/predictors.md" in with_blocks


@pytest.mark.parametrize("path", [p for p in DOCS if python_blocks(p)], ids=lambda p: p.relative_to(ROOT).as_posix())
def test_python_blocks_run(path, tmp_path):
    blocks = []
    for line, code in python_blocks(path):
        first = code.lstrip().splitlines()[0] if code.strip() else ""
        skip = SKIP.match(first)
        if skip:
            assert skip.group(1).strip(" ():-"), f"{path.name}:{line}: a skipped block must say why"
            continue
        blocks.append((line, code))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT)]), "OMP_NUM_THREADS": "1",
           "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", _runner(path, blocks)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]


def _diagram() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## What happens in one exploration trial", 1)[1]
    return section.split("```", 2)[1]


LAYERS = ("core", "world", "robot", "uncertainty", "datagen", "predictors", "allocation", "mission",
          "experiment", "interfaces")


def _resolve(dotted: str):
    """The object ``genexplore.<dotted>`` names: the longest importable module, then attributes."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module("genexplore." + ".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for name in parts[i:]:
            obj = getattr(obj, name)
        return obj
    raise ModuleNotFoundError(dotted)


def test_readme_diagram_names_what_the_code_has():
    diagram = _diagram()
    names = set(re.findall(rf"\b(?:{'|'.join(LAYERS)})(?:\.[A-Za-z_]\w*)+", diagram))
    assert len(names) >= 10, names
    missing = []
    for name in sorted(names):
        try:
            _resolve(name)
        except (ImportError, AttributeError):
            missing.append(name)
    assert not missing, f"README.md's diagram names what genexplore does not have: {missing}"

    from genexplore.mission import MissionConfig
    from genexplore.uncertainty.signals import available_signals

    listed = re.search(r"uncertainty\.signals \(([^)]*)\)", diagram).group(1)
    assert sorted(s.strip() for s in listed.split("|")) == sorted(available_signals())
    period = float(re.search(r"every ([\d.]+) s of simulated time", diagram).group(1))
    assert period == MissionConfig().prediction_period_s


def test_readme_diagram_calls_take_the_arguments_it_shows():
    import inspect

    calls = re.findall(rf"\b((?:{'|'.join(LAYERS)})(?:\.[A-Za-z_]\w*)+)\(([^)]*)\)", _diagram())
    assert len(calls) >= 3, calls
    for name, args in calls:
        params = inspect.signature(_resolve(name)).parameters
        shown = [a.strip() for a in args.split(",") if a.strip()]
        unknown = [a for a in shown if a not in params]
        assert not unknown, f"README.md's diagram calls {name}({args}) but it takes {list(params)}"
        required = [p for p, v in params.items() if v.default is inspect.Parameter.empty
                    and v.kind in (v.POSITIONAL_ONLY, v.POSITIONAL_OR_KEYWORD) and p != "self"]
        assert set(required) <= set(shown), f"{name}({args}) leaves out {set(required) - set(shown)}"


# -- the documentation's command lines ------------------------------------------------------------
def command_lines(path: Path) -> list[tuple[int, str]]:
    """``(line, command)`` of every ``genexplore ...`` command in the plain (not ``python``)
    code blocks of ``path`` (backslash continuations joined, a trailing ``# comment`` dropped;
    a line that elides options with ``...`` is left out)."""
    out, fence, joined, start = [], None, "", None
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if line.startswith("```"):
            fence = None if fence is not None else (line[3:].strip() or "plain")
            continue
        if fence not in ("plain", "bash", "sh", "console"):
            continue
        start = number if start is None else start
        joined += line.rstrip().rstrip("\\").rstrip() + " "
        if line.rstrip().endswith("\\"):
            continue
        cmd = re.split(r"\s#\s", " " + joined.strip(), maxsplit=1)[0].strip()
        if cmd.startswith("genexplore ") and " ... " not in f"{cmd} ":  # "..." elides the rest
            out.append((start, cmd))
        joined, start = "", None
    return out


def _parse(command, name: str, args: list[str], parent=None) -> None:
    """Parse ``args`` the way the command line would, without running anything."""
    ctx = command.make_context(name, list(args), parent=parent)
    if hasattr(command, "resolve_command"):  # a group: parse the subcommand's own arguments
        protected = getattr(ctx, "_protected_args", None) or getattr(ctx, "protected_args", [])
        rest = [*protected, *ctx.args]
        sub_name, sub, sub_args = command.resolve_command(ctx, rest)
        _parse(sub, sub_name, sub_args, ctx)


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_documented_command_lines_parse(path):
    """Every ``genexplore`` command line of the docs names a real command with real options
    (parsed, not run: many of them train models or run experiments for minutes)."""
    import shlex
    import warnings

    import typer

    from genexplore.cli import app

    root = typer.main.get_command(app)
    bad = []
    for line, cmd in command_lines(path):
        words = [w for w in shlex.split(cmd)[1:] if not w.startswith("$(")]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                _parse(root, "genexplore", words)
        except Exception as exc:  # click's UsageError, BadParameter, NoSuchOption
            bad.append(f"{path.name}:{line}: {cmd}: {exc}")
    assert not bad, "\n".join(bad)
