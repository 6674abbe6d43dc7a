"""Inputs no real run needs are refused with one line (exit 2) before any work: negative seeds,
a time step that would take millions of steps, an impossible output name, absurd counts."""

from __future__ import annotations

import pytest

from genexplore.cli import main
from genexplore.core.errors import InputError
from genexplore.mission import MissionConfig
from tests.helpers.predictors import write_tiny_store


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    folder = tmp_path_factory.mktemp("map")
    assert main(["map", "generate", "--seed", "1", "--size-m", "30", "--out", str(folder / "m.yaml")]) == 0
    return folder / "m.yaml"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return write_tiny_store(tmp_path_factory.mktemp("store") / "tiny.zarr")


def _one_line(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1, err


def test_explore_refuses_a_negative_seed_a_tiny_step_and_an_impossible_out(plan, tmp_path, capsys):
    base = ["explore", "--map", str(plan), "--no-progress", "--time-cap-s", "5"]
    _one_line(capsys, [*base, "--out", str(tmp_path / "o"), "--seed", "-1"], "--seed")
    _one_line(capsys, [*base, "--out", str(tmp_path / "o"), "--dt-s", "1e-7"], "more than 1,000,000 steps")
    _one_line(capsys, [*base, "--out", str(tmp_path / ("a" * 300))], "--out")
    assert not (tmp_path / "o").exists()


def test_experiment_refuses_a_negative_seed(tmp_path, capsys):
    _one_line(capsys, ["experiment", "--trials", "1", "--seed", "-3", "--out", str(tmp_path / "e")], "--seed")


def test_evaluate_refuses_absurd_samples_and_a_negative_seed(store, tmp_path, capsys):
    base = ["predictor", "evaluate", "--data", str(store), "--models", "prior", "--out", str(tmp_path / "e")]
    _one_line(capsys, [*base, "--samples", "100000"], "--samples")
    _one_line(capsys, [*base, "--seed", "-1"], "--seed")
    assert not (tmp_path / "e").exists()


def test_generate_refuses_a_split_larger_than_any_run_needs(tmp_path, capsys):
    _one_line(capsys, ["dataset", "generate", "--train-maps", "100000000000000000000", "--out",
                       str(tmp_path / "d.zarr")], "n_maps must be an integer in [1, 1000000]")
    assert not (tmp_path / "d.zarr").exists()


def test_the_library_bounds_the_steps_and_the_samples():
    with pytest.raises(InputError, match="more than 1,000,000 steps"):
        MissionConfig(dt_s=1e-4, prediction_period_s=1e-4 * 5, time_cap_s=1000.0)
    MissionConfig(dt_s=0.5, time_cap_s=400.0)  # the default scale passes
    from genexplore.predictors.evaluate import MAX_EVAL_SAMPLES

    assert MAX_EVAL_SAMPLES == 256


def test_explore_locks_its_output_folder_and_cleans_a_killed_runs_temporaries(plan, tmp_path, capsys):
    from genexplore.core.fileio import exclusive_lock

    out = tmp_path / "run"
    out.mkdir()
    leftover = out / ".results.png.k2j3x9qa.png"  # what a kill -9 inside atomic_path leaves
    leftover.write_bytes(b"half a png")
    keep = out / ".notes.txt"
    keep.write_text("a user's file")
    argv = ["explore", "--map", str(plan), "--out", str(out), "--no-progress", "--time-cap-s", "3",
            "--predictor", "prior"]
    with exclusive_lock(out / ".lock", "test"):
        _one_line(capsys, argv, "is being written by another process")
    assert leftover.exists()
    assert main(argv) == 0
    assert not leftover.exists() and keep.exists() and (out / "results.png").is_file()


def test_remove_atomic_leftovers_takes_only_atomic_temporaries(tmp_path):
    from genexplore.core.fileio import atomic_path, remove_atomic_leftovers

    with atomic_path(tmp_path / "a.png") as tmp:
        tmp.write_bytes(b"x")
        twin = tmp.with_name(tmp.name)  # the name atomic_path chose
    (tmp_path / twin.name).write_bytes(b"left over")
    for name in (".a.png", ".hidden", "a.png.tmp", ".b.csv.abcdefgh.png"):
        (tmp_path / name).write_bytes(b"keep")
    removed = remove_atomic_leftovers(tmp_path)
    assert [p.name for p in removed] == [twin.name]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([".a.png", ".b.csv.abcdefgh.png", ".hidden",
                                                                 "a.png", "a.png.tmp"])


def test_explore_scores_the_signals_only_when_asked(plan, tmp_path, capsys):
    import json

    from genexplore.mission.config import SCORED_SIGNALS

    argv = ["explore", "--map", str(plan), "--no-progress", "--time-cap-s", "5", "--predictor", "prior"]
    assert main([*argv, "--out", str(tmp_path / "plain")]) == 0
    assert main([*argv, "--out", str(tmp_path / "scored"), "--score-signals"]) == 0
    capsys.readouterr()
    plain = json.loads((tmp_path / "plain" / "trial" / "log.json").read_text())
    scored = json.loads((tmp_path / "scored" / "trial" / "log.json").read_text())
    assert plain["config"]["scored_signals"] == [] and scored["config"]["scored_signals"] == list(SCORED_SIGNALS)
    import numpy as np

    a = np.load(tmp_path / "plain" / "trial" / "arrays.npz")["trajectory_m"]
    b = np.load(tmp_path / "scored" / "trial" / "arrays.npz")["trajectory_m"]
    np.testing.assert_array_equal(a, b)  # scoring never changes the trial


def test_experiment_can_leave_the_signal_scores_out(tmp_path, capsys):
    import json

    out = tmp_path / "exp"
    assert main(["experiment", "--rewards", "visible", "--trials", "1", "--size-m", "30", "--time-cap-s", "5",
                 "--predictor", "prior", "--workers", "1", "--no-progress", "--no-score-signals",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    log = json.loads((out / "trials" / "visible" / "0" / "log.json").read_text())
    assert log["config"]["scored_signals"] == []
    assert (out / "uncertainty.md").is_file()  # the driving signal is still scored
