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
