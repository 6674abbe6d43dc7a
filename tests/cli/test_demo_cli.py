"""``genexplore demo``: bad options are refused before anything is written."""

from __future__ import annotations

import pytest

from genexplore.cli import main
from tests.helpers.cli import one_line_error, run_cli


@pytest.mark.parametrize("argv,needle", [
    (["--predictor", "bogus"], "unknown predictor 'bogus'"),
    (["--seed", "-1"], "--seed must be an integer in [0, inf]"),
    (["--predictor", "bogus", "--trials", "1"], "unknown predictor 'bogus'"),
], ids=["predictor", "seed", "predictor-trials"])
def test_bad_option_refused_before_writing(tmp_path, capsys, argv, needle):
    out = tmp_path / "demo"
    code, _, err = run_cli(capsys, "demo", "--out", out, *argv)
    assert code == 2 and needle in one_line_error(err)
    assert not out.exists()  # it once wrote the town, the rollout and the GIF first


def test_out_that_is_a_file_refused(tmp_path, capsys):
    out = tmp_path / "demo"
    out.write_text("x")
    code = main(["demo", "--out", str(out), "--skip-experiment"])
    _, err = capsys.readouterr()
    assert code == 2 and f"--out {out} exists and is not a folder" in err
    assert out.read_text() == "x"


#: Run in a fresh interpreter: hide the top-level modules named in argv[1] (JSON), then run
#: ``genexplore demo`` with the arguments that follow.
_HIDDEN_RUN = """
import json, sys

HIDDEN = set(json.loads(sys.argv[1]))


class Hide:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in HIDDEN:
            raise ModuleNotFoundError(f"No module named {name!r} (hidden by the test)", name=name)
        return None


sys.meta_path.insert(0, Hide())
from genexplore.cli import main

sys.exit(main(sys.argv[2:]))
"""


def _base_closure() -> set[str]:
    """The installed distributions genexplore's own dependencies (pyproject.toml's
    ``[project] dependencies``, no extra) bring in, transitively, as normalised names."""
    import re
    import tomllib
    from importlib import metadata
    from pathlib import Path

    from packaging.requirements import Requirement

    def norm(name: str) -> str:
        return re.sub(r"[-_.]+", "-", name).lower()

    pyproject = tomllib.loads((Path(__file__).parents[2] / "pyproject.toml").read_text())
    todo = [(Requirement(r), ("",)) for r in pyproject["project"]["dependencies"]]
    seen: set[str] = set()
    while todo:
        req, extras = todo.pop()
        if req.marker is not None and not any(req.marker.evaluate({"extra": e}) for e in extras):
            continue
        if norm(req.name) in seen:
            continue
        try:
            dist = metadata.distribution(req.name)
        except metadata.PackageNotFoundError:  # optional on this platform
            continue
        seen.add(norm(req.name))
        todo += [(Requirement(r), ("", *req.extras)) for r in dist.requires or []]
    return seen


@pytest.mark.slow  # a 100 m town, its rollout and a 3 x 1 trial experiment of 10 s: ~15-40 s
def test_demo_runs_on_the_base_install_and_prints_the_headline(tmp_path):
    """``make demo`` installs no extra: the demo must run with only genexplore's dependencies,
    so every other installed package (ray, onnx, openvino, transformers, playwright, pytest...)
    is hidden from it."""
    import json
    import re
    import subprocess
    import sys
    from importlib import metadata

    base = _base_closure() | {"genexplore"}
    hidden = sorted(top for top, dists in metadata.packages_distributions().items()
                    if not any(re.sub(r"[-_.]+", "-", d).lower() in base for d in dists))
    for extra in ("ray", "onnxruntime", "openvino", "transformers", "playwright"):
        assert extra in hidden or extra not in metadata.packages_distributions()
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-c", _HIDDEN_RUN, json.dumps(hidden), "demo", "--out", str(out), "--trials", "1",
         "--time-cap-s", "10", "--workers", "1"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("town.yaml", "rollout.png", "rollout.gif", "experiment/results.png",
                 "experiment/thresholds.md", "experiment/animation.gif", "experiment/replay.html"):
        assert (out / name).is_file(), name
    lines = proc.stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("time to predicted-map accuracy"))
    assert lines[start + 1].split()[:2] == ["setting", "95"]
    assert [line.split()[0] for line in lines[start + 2: start + 5]] == ["constant", "visible", "generative"]
