"""``genexplore experiment --maps``, ``--robots`` (one size and a sweep) and ``--comm-range-m``:
end to end on tiny maps, one-line refusals before anything is written, options reaching the config."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from genexplore.cli import main
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid
from genexplore.world.mapio import save_map
from tests.helpers.cli import run_cli as run

FAST = ("--predictor", "prior", "--time-cap-s", "5", "--workers", "1", "--no-progress")



def walled(h: int, w: int) -> np.ndarray:
    """A free rectangle walled all round (no free edge cell), with an inner wall."""
    cells = np.full((h, w), FREE, dtype=np.uint8)
    cells[:2, :] = cells[-2:, :] = OCCUPIED
    cells[:, :2] = cells[:, -2:] = OCCUPIED
    cells[h // 2: h // 2 + 2, 4: w // 2] = OCCUPIED
    return cells


@pytest.fixture()
def maps_dir(tmp_path) -> Path:
    """Two maps: a non-square 0.1 m floor (ROS YAML + PGM) and a 0.5 m map far from the origin."""
    folder = tmp_path / "maps"
    folder.mkdir()
    save_map(folder / "a_floor.yaml", OccupancyGrid(walled(80, 140), 0.1, (0.0, 0.0)))
    save_map(folder / "b_far.npz", OccupancyGrid(walled(40, 40), 0.5, (25_000.0, -7_000.0)))
    return folder


@pytest.mark.slow  # four short missions and the experiment's figures: ~10-30 s
def test_maps_folder_runs_one_trial_per_map_and_resumes(tmp_path, capsys, maps_dir):
    out = tmp_path / "exp"
    argv = ("experiment", "--maps", maps_dir, "--rewards", "constant,visible", "--out", out, *FAST)
    code, stdout, err = run(capsys, *argv)
    assert code == 0, err
    assert "trials: 4 run, 0 already finished" in stdout
    for name in ("results.png", "thresholds.md", "thresholds.csv", "uncertainty.csv", "animation.gif"):
        assert (out / name).is_file(), name
    stored = json.loads((out / "experiment.json").read_text())["config"]
    assert stored["maps"] == [str((maps_dir / "a_floor.yaml").resolve()), str((maps_dir / "b_far.npz").resolve())]
    assert stored["trials"] == 2 and stored["mission"]["start"] == "region"
    for trial, (shape, res, origin) in enumerate((((80, 140), 0.1, [0.0, 0.0]), ((40, 40), 0.5, [25_000.0, -7_000.0]))):
        payload = json.loads((out / "trials" / "visible" / str(trial) / "log.json").read_text())
        meta = payload["meta"]
        assert meta["town"]["map_file"] == stored["maps"][trial] and meta["town"]["seed"] == [0, trial]
        assert meta["origin_m"] == origin and meta["resolution_m"] == res
        starts = np.asarray(meta["starts_m"])
        rows = ((starts[:, 1] - origin[1]) / res).astype(int)
        cols = ((starts[:, 0] - origin[0]) / res).astype(int)
        assert (walled(*shape)[rows, cols] == FREE).all()  # started inside although the edge is wall
        # the 0.1 m map's cell-counted settings follow its cell size
        assert payload["config"]["lidar"]["n_rays"] > (360 if res == 0.1 else 0)
    # the same start seed for both rewards of a map (paired)
    a = json.loads((out / "trials" / "constant" / "0" / "log.json").read_text())["meta"]["starts_m"]
    b = json.loads((out / "trials" / "visible" / "0" / "log.json").read_text())["meta"]["starts_m"]
    assert a == b
    code, stdout, err = run(capsys, *argv)
    assert code == 0, err
    assert "trials: 0 run, 4 already finished" in stdout
    # a map edited after the start is noticed on resume, before any trial
    save_map(maps_dir / "b_far.npz", OccupancyGrid(walled(40, 42), 0.5, (25_000.0, -7_000.0)))
    code, _, err = run(capsys, *argv)
    assert code == 2 and err.count("\n") == 1 and "different config" in err


@pytest.mark.parametrize("spec, message", [
    ("missing", "no such folder or map file"),
    ("empty", "holds no map file"),
    ("nomatch/*.yaml", "matches no map file"),
    ("bad", "bad.npz"),
    ("walls", "walls.npz"),
])
def test_bad_maps_are_one_line_and_nothing_is_written(tmp_path, capsys, spec, message):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no map here")
    (tmp_path / "nomatch").mkdir()
    (tmp_path / "bad").mkdir()
    save_map(tmp_path / "bad" / "good.npz", OccupancyGrid(walled(30, 30), 0.5))
    (tmp_path / "bad" / "bad.npz").write_bytes(b"not a zip file")
    (tmp_path / "walls").mkdir()
    save_map(tmp_path / "walls" / "walls.npz", OccupancyGrid(np.full((30, 30), OCCUPIED, np.uint8), 0.5))
    out = tmp_path / "exp"
    code, _, err = run(capsys, "experiment", "--maps", tmp_path / spec, "--rewards", "constant", "--out", out, *FAST)
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_glob_selects_maps_and_trials_must_match(tmp_path, capsys, maps_dir):
    from genexplore.experiment.maps import resolve_maps

    assert [p.name for p in resolve_maps(str(maps_dir / "*.npz"))] == ["b_far.npz"]
    assert [p.name for p in resolve_maps(maps_dir)] == ["a_floor.yaml", "b_far.npz"]  # not the PGM
    save_map(maps_dir / "c_town.yaml", OccupancyGrid(walled(30, 30), 0.5), labels=np.zeros((30, 30), np.int32))
    assert (maps_dir / "c_town.labels.npz").is_file()
    assert [p.name for p in resolve_maps(maps_dir)] == ["a_floor.yaml", "b_far.npz", "c_town.yaml"]
    (maps_dir / "c_town.yaml").unlink()
    code, _, err = run(capsys, "experiment", "--maps", maps_dir, "--trials", "3", "--out", tmp_path / "o", *FAST)
    assert code == 2 and "--trials 3" in err and "2 map(s)" in err
    code, _, err = run(capsys, "experiment", "--maps", maps_dir, "--size-m", "30", "--out", tmp_path / "o", *FAST)
    assert code == 2 and "--size-m" in err
    assert not (tmp_path / "o").exists()


def _config_written(monkeypatch, capsys, tmp_path, *argv) -> dict:
    """The experiment config the CLI builds for ``argv``, captured where it would start work."""
    import genexplore.experiment.run as experiment
    import genexplore.experiment.sweep as sweep

    seen = {}

    class _Stop(Exception):
        pass

    def capture(config, *args, **kwargs):
        seen["config"] = config
        seen["args"] = args  # run_experiment(config, out), run_sweep(config, robots, out)
        raise _Stop

    with monkeypatch.context() as m:
        m.setattr(experiment, "run_experiment", capture)
        m.setattr(sweep, "run_sweep", capture)
        with pytest.raises(_Stop):
            main(["experiment", "--out", str(tmp_path / "o"), *map(str, argv)])
    capsys.readouterr()
    return seen


def test_comm_range_and_robots_reach_the_config(tmp_path, capsys, monkeypatch):
    seen = _config_written(monkeypatch, capsys, tmp_path, "--comm-range-m", "25", "--robots", "7", *FAST)
    mission = seen["config"].mission
    assert mission.network.range_m == 25.0 and mission.n_robots == 7
    default = _config_written(monkeypatch, capsys, tmp_path, *FAST)["config"]
    assert default.mission.network.range_m is None and default.mission.n_robots == 3
    # a town experiment's experiment.json has no maps keys (folders written before them still resume)
    assert "maps" not in default.to_dict() and "map_digests" not in default.to_dict()
    sweep = _config_written(monkeypatch, capsys, tmp_path, "--robots", "5,1,3", *FAST)
    assert sweep["args"][0] == (1, 3, 5)


def test_comm_range_reaches_the_explore_mission(tmp_path, capsys, monkeypatch):
    import genexplore.mission as mission

    seen = {}

    class _Stop(Exception):
        pass

    def capture(grid, config, rng, **kwargs):
        seen["config"] = config
        seen["predictor"] = kwargs["predictor"]
        raise _Stop

    path = save_map(tmp_path / "m.npz", OccupancyGrid(walled(40, 60), 0.5))
    monkeypatch.setattr(mission, "run_trial", capture)
    with pytest.raises(_Stop):
        main(["explore", "--map", str(path), "--out", str(tmp_path / "o"), "--comm-range-m", "12.5",
              "--robots", "4", "--predictor", "prior", "--large-maps", "downscale", "--no-progress"])
    stdout = capsys.readouterr().out
    assert seen["config"].network.range_m == 12.5 and seen["config"].n_robots == 4
    assert "communication range 12.5 m" in stdout
    assert seen["predictor"].large == "downscale"


def test_large_maps_mode_reaches_the_map_experiment(tmp_path, capsys, monkeypatch, maps_dir):
    seen = _config_written(monkeypatch, capsys, tmp_path, "--maps", maps_dir, "--large-maps", "downscale", *FAST)
    assert seen["config"].large_maps == "downscale" and seen["config"].to_dict()["large_maps"] == "downscale"
    assert _config_written(monkeypatch, capsys, tmp_path, "--maps", maps_dir, *FAST)["config"].large_maps == "tile"
    for extra, message in ((("--large-maps", "downscale"), "applies to --maps"),
                           (("--maps", maps_dir, "--large-maps", "shrink"), "--large-maps")):
        code, _, err = run(capsys, "experiment", "--out", tmp_path / "o2", *extra, *FAST)
        assert code == 2 and message in err and err.count("\n") == 1, err


@pytest.mark.parametrize("command", ["experiment", "explore"])
@pytest.mark.parametrize("extra, message", [
    (("--comm-range-m", "-1"), "--comm-range-m"),
    (("--comm-range-m", "0"), "--comm-range-m"),
    (("--comm-range-m", "1e9"), "--comm-range-m"),
    (("--robots", "0"), "--robots"),
    (("--robots", "31"), "--robots"),
])
def test_bad_team_and_range_are_one_line(tmp_path, capsys, command, extra, message):
    path = save_map(tmp_path / "m.npz", OccupancyGrid(walled(40, 60), 0.5))
    where = ("--map", path) if command == "explore" else ("--size-m", "30")
    out = tmp_path / "o"
    code, _, err = run(capsys, command, *where, "--out", out, "--predictor", "prior", "--no-progress", *extra)
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not out.exists()


@pytest.mark.parametrize("text", ["1,1", "1,x", "", "2,40"])
def test_bad_sweeps_are_refused(tmp_path, capsys, text):
    code, _, err = run(capsys, "experiment", "--robots", text, "--size-m", "30", "--out", tmp_path / "o", *FAST)
    assert code == 2 and "--robots" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # six short missions and two experiments' figures: ~15-40 s
def test_team_size_sweep_pairs_trials_writes_its_figure_and_resumes(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ("experiment", "--robots", "1,2", "--trials", "2", "--size-m", "30", "--rewards", "visible",
            "--out", out, *FAST)
    code, stdout, err = run(capsys, *argv)
    assert code == 0, err
    assert f"robots 1: trials 2 run, 0 already finished (in {out / 'robots-1'})" in stdout
    for name in ("sweep.json", "team_size.png", "team_size.csv", "team_size.md"):
        assert (out / name).is_file() and str(out / name) in stdout
    for n in (1, 2):
        assert json.loads((out / f"robots-{n}" / "experiment.json").read_text())["config"]["mission"]["n_robots"] == n
        assert (out / f"robots-{n}" / "thresholds.csv").is_file()
    # paired: trial i of every team size explores the same town, and the first robot starts
    # from the same cell
    for i in (0, 1):
        metas = [json.loads((out / f"robots-{n}" / "trials" / "visible" / str(i) / "log.json").read_text())["meta"]
                 for n in (1, 2)]
        assert metas[0]["town"]["seed"] == metas[1]["town"]["seed"] == [0, i]
        assert metas[0]["starts_m"][0] == metas[1]["starts_m"][0]
        assert len(metas[1]["starts_m"]) == 2
    table = pd.read_csv(out / "team_size.csv")
    assert set(table["robots"]) == {1, 2} and set(table["trials"]) == {2}
    assert {"median_s", "q25_s", "q75_s"} <= set(table.columns)
    code, stdout, err = run(capsys, *argv)
    assert code == 0 and "robots 2: trials 0 run, 2 already finished" in stdout
    code, _, err = run(capsys, *argv[:2], "1,3", *argv[3:])
    assert code == 2 and "different config" in err and err.count("\n") == 1
    assert not (out / "robots-3").exists()


def test_sweep_over_maps_checks_every_team_size_before_writing(tmp_path, capsys):
    folder = tmp_path / "small"
    folder.mkdir()
    save_map(folder / "room.npz", OccupancyGrid(walled(14, 14), 0.5))  # room for a few robots only
    out = tmp_path / "sweep"
    code, _, err = run(capsys, "experiment", "--maps", folder, "--robots", "1,10", "--out", out, *FAST)
    assert code == 2 and err.count("\n") == 1 and "room.npz" in err, err
    assert not out.exists()
