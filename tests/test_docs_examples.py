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
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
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
