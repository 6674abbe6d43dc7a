"""Library messages speak the library's words: no CLI flag (``--out``, ``--maps``,
``--backend`` ...) appears in a string of any module outside ``genexplore/cli/``.  A library
function is also called from Python, where no flag exists; the message names the thing instead
("output folder", "map files", "the backend 'ray'"), and the command line, which owns its
flags, may re-word.  Docstrings (which may describe the command that calls a function) and
``argparse`` option names are not messages and are skipped."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from genexplore.core.errors import InputError
from genexplore.core.parallel import check_backend
from genexplore.experiment.config import ExperimentConfig
from genexplore.mission import MissionConfig

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "genexplore"
FLAG = re.compile(r"(?<![\w-])--[a-z]")


def _flag_strings(source: str) -> list[tuple[int, str]]:
    tree = ast.parse(source)
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            skip.add(id(node.value))  # docstrings and bare string statements
        if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "add_argument":
            skip.update(id(n) for n in ast.walk(node))
    return [(node.lineno, node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str)
            and id(node) not in skip and FLAG.search(node.value)]


def test_the_scan_finds_a_flag_in_a_message_and_skips_docstrings():
    source = ('"""Run with --out."""\n'
              'def f(out):\n'
              '    """Called by ``genexplore x --out``."""\n'
              '    raise ValueError(f"{out}: use another --out")\n')
    assert [line for line, _ in _flag_strings(source)] == [4]


def test_no_library_string_names_a_cli_flag():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.relative_to(PACKAGE).parts[0] == "cli":
            continue
        found += [f"{path.relative_to(PACKAGE)}:{line}: {text!r}"
                  for line, text in _flag_strings(path.read_text(encoding="utf-8"))]
    assert not found, "\n".join(found)


def test_an_output_path_that_is_a_file_is_named_as_the_output_folder(tmp_path):
    from genexplore.experiment.run import run_experiment
    from genexplore.experiment.sweep import run_sweep

    out = tmp_path / "out"
    out.write_text("x")
    config = ExperimentConfig(rewards=("visible",), trials=1, mission=MissionConfig(predictor="prior"))
    for call in (lambda: run_experiment(config, out, workers=1, progress=False),
                 lambda: run_sweep(config, (1, 3), out, workers=1, progress=False)):
        with pytest.raises(NotADirectoryError, match=f"^output folder {re.escape(str(out))} exists"):
            call()
    assert out.read_text() == "x"


def test_a_ray_address_without_the_ray_backend_names_both():
    with pytest.raises(InputError, match="a Ray address needs the backend 'ray', got backend 'local'"):
        check_backend("local", None, "auto")
