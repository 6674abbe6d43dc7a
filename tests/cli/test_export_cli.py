"""``genexplore export mcap`` and ``experiment --mcap``: files written, one-line errors."""

from __future__ import annotations

import pytest

pytest.importorskip("mcap_ros2", reason="needs the ros extra (mcap, mcap-ros2-support)")

from genexplore.cli import main  # noqa: E402
from tests.helpers.cli import one_line_error, run_cli  # noqa: E402
from tests.helpers.missions import stand_in_experiment, tiny_trial  # noqa: E402


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    log = tiny_trial(seed=0, reward="visible", time_cap_s=15.0, snapshot_coverages=(0.2,),
                     frame_period_s=0.0)
    return log.save(tmp_path_factory.mktemp("trial") / "0")


def test_export_mcap_writes_a_readable_file(run_dir, tmp_path, capsys):
    from mcap.reader import make_reader

    out = tmp_path / "sub" / "trial.mcap"
    code = main(["export", "mcap", str(run_dir), "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert f"wrote {out}" in stdout
    with open(out, "rb") as fh:
        summary = make_reader(fh).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert {"/map", "/predicted_map", "/generative_entropy", "/tasks", "/tf", "/robot_0/pose",
            "/robot_0/path"} <= topics
    assert not list(out.parent.glob(".*"))  # no temporary file left beside it


@pytest.mark.parametrize("make,needle", [
    (lambda p: p, "missing log.json"),
    (lambda p: (p.mkdir(), (p / "log.json").write_text('{"format": "other"}'), p)[-1],
     "is not a genexplore trial log"),
    (lambda p: (p.mkdir(), (p / "log.json").write_text("{oops"), p)[-1], "not valid JSON"),
], ids=["missing", "other-format", "bad-json"])
def test_bad_run_dir_is_one_line_exit_2(tmp_path, capsys, make, needle):
    run_dir = make(tmp_path / "run")
    out = tmp_path / "trial.mcap"
    code, _, err = run_cli(capsys, "export", "mcap", run_dir, "--out", out)
    line = one_line_error(err)
    assert code == 2 and line.startswith("error: ") and needle in line
    assert not out.exists()


def test_experiment_mcap_writes_one_per_trial(run_dir, tmp_path, capsys, monkeypatch):
    # the experiment's trials are the tiny saved one, copied (the experiment is tested elsewhere)
    stand_in_experiment(monkeypatch, run_dir)
    out = tmp_path / "exp"
    argv = ["experiment", "--rewards", "constant", "--out", str(out), "--trials", "2",
            "--predictor", "prior", "--time-cap-s", "5", "--size-m", "30", "--workers", "1",
            "--no-progress", "--mcap"]
    assert main(argv) == 0, capsys.readouterr().err
    assert "trial.mcap: 2 written" in capsys.readouterr().out
    first = out / "trials" / "constant" / "0" / "trial.mcap"
    assert first.is_file() and (out / "trials" / "constant" / "1" / "trial.mcap").is_file()
    stamp = first.stat().st_mtime_ns
    assert main(argv) == 0
    assert "trial.mcap: 0 written" in capsys.readouterr().out  # only where one is missing
    assert first.stat().st_mtime_ns == stamp
