"""``genexplore explore``: a floor plan at 0.1 m explored end to end, given starts on a map far
from the origin, cells outside the world, and one-line refusals before anything is written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from genexplore.cli import main
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from genexplore.world.mapio import save_map
from tests.helpers.cli import run_cli as run

FAST = ("--predictor", "prior", "--time-cap-s", "5", "--no-progress")



def floor_plan_cells() -> np.ndarray:
    """A 16 m x 10 m floor at 0.1 m (160 x 100 cells, non-square): an outer wall all round, a
    corridor along the bottom, three rooms above it with 1.2 m doors, and a closed closet."""
    cells = np.full((100, 160), FREE, dtype=np.uint8)
    cells[:2, :] = cells[-2:, :] = OCCUPIED
    cells[:, :2] = cells[:, -2:] = OCCUPIED
    cells[30:32, :] = OCCUPIED  # corridor wall (y = 3 m)
    for x in (50, 100, 130):  # room walls
        cells[30:, x:x + 2] = OCCUPIED
    for door in (20, 70, 112):  # doors into the rooms
        cells[30:32, door:door + 12] = FREE
    cells[80:, 130:] = OCCUPIED  # a closet, walled shut
    cells[84:96, 134:156] = FREE
    return cells


@pytest.fixture()
def plan_yaml(tmp_path) -> Path:
    return save_map(tmp_path / "plan.yaml", OccupancyGrid(floor_plan_cells(), 0.1, (0.0, 0.0)))


@pytest.mark.slow  # a whole mission, three figures and a GIF: ~3-10 s
def test_floor_plan_is_explored_end_to_end(tmp_path, capsys, plan_yaml):
    out = tmp_path / "run"
    code, stdout, err = run(capsys, "explore", "--map", plan_yaml, "--out", out, "--robots", "2",
                            "--seed", "4", *FAST)
    assert code == 0, err
    for name in ("trial/log.json", "results.png", "final_map.png", "animation.gif"):
        assert (out / name).is_file(), name
    assert f"outputs in {out}" in stdout and str(out / "results.png") in stdout
    assert "outside the world" not in stdout  # the plan has no unknown cells
    meta = json.loads((out / "trial" / "log.json").read_text())["meta"]
    starts = np.asarray(meta["starts_m"])
    assert starts.shape == (2, 2)
    cells = floor_plan_cells()
    rows, cols = (starts[:, 1] / 0.1).astype(int), (starts[:, 0] / 0.1).astype(int)
    assert (cells[rows, cols] == FREE).all()
    assert not ((rows >= 84) & (cols >= 134)).any()  # never in the closet
    series = __import__("pandas").read_parquet(out / "trial" / "series.parquet")
    assert series["explored"].iloc[-1] > series["explored"].iloc[0] > 0.0
    assert f"({starts[0, 0]:.2f}, {starts[0, 1]:.2f})" in stdout


def explore_mission_only(monkeypatch, capsys, *argv):
    """``(trial log, stdout)`` of ``genexplore explore *argv`` stopped when its mission ends:
    the figures and the animation after it are the end-to-end test's (above), and they are
    what takes the time."""
    import genexplore.mission as mission

    real_run_trial, logs = mission.run_trial, []

    class _Stop(Exception):
        pass

    def mission_then_stop(*args, **kwargs):
        logs.append(real_run_trial(*args, **kwargs))
        raise _Stop

    monkeypatch.setattr(mission, "run_trial", mission_then_stop)
    with pytest.raises(_Stop):
        main(["explore", *map(str, argv), "--predictor", "prior", "--time-cap-s", "1",
              "--no-progress"])
    return logs[0], capsys.readouterr().out


def test_given_starts_on_a_map_far_from_the_origin(tmp_path, capsys, monkeypatch):
    path = save_map(tmp_path / "far.npz", OccupancyGrid(floor_plan_cells(), 0.1, (1000.0, -500.0)))
    log, _ = explore_mission_only(monkeypatch, capsys, "--map", path, "--out", tmp_path / "run",
                                  "--start", "1005,-498", "--start", "1003.05,-497.95",
                                  "--reward", "visible")
    np.testing.assert_allclose(log.meta["starts_m"], [[1005.0, -498.0], [1003.05, -497.95]])
    assert log.config.n_robots == 2 and log.config.reward == "visible"
    assert log.meta["origin_m"] == [1000.0, -500.0]


def test_unknown_cells_are_outside_the_world_and_said(tmp_path, capsys, monkeypatch):
    cells = np.full((120, 180), UNKNOWN, dtype=np.uint8)
    cells[10:110, 10:170] = floor_plan_cells()
    path = save_map(tmp_path / "ros.yaml", OccupancyGrid(cells, 0.1, (-3.0, 2.0)))
    log, stdout = explore_mission_only(monkeypatch, capsys, "--map", path, "--out", tmp_path / "run",
                                       "--robots", "1")
    n_unknown = int((cells == UNKNOWN).sum())
    assert f"{n_unknown} cells unknown in the map are outside the world: not traversable, not counted" in stdout
    assert log.meta["n_outside"] == n_unknown


@pytest.mark.parametrize("extra, message", [
    (("--start", "0.05,0.05"), "inside an obstacle"),
    (("--start", "50,3"), "outside the map"),
    (("--start", "3"), "--start must be X,Y"),
    (("--start", "3,2", "--robots", "2"), "one --start per robot"),
    (("--robots", "31"), "--robots"),
    (("--robots", "0"), "--robots"),
    (("--reward", "nope"), "--reward"),
    (("--entropy", "nope"), "--entropy"),
    (("--predictor", "no-such-model"), "unknown predictor"),
    (("--time-cap-s", "-1"), "time_cap_s"),
    (("--dt-s", "0.7"), "whole multiple"),
])
def test_bad_input_is_one_line_before_anything_is_written(tmp_path, capsys, plan_yaml, extra, message):
    out = tmp_path / "run"
    argv = ["explore", "--map", plan_yaml, "--out", out, "--predictor", "prior", "--no-progress", *extra]
    code, stdout, err = run(capsys, *argv)
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_missing_map_is_one_line(tmp_path, capsys):
    code, _, err = run(capsys, "explore", "--map", tmp_path / "none.yaml", "--out", tmp_path / "o", *FAST)
    assert code == 2 and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_animation_of_a_large_map_keeps_frames_small(tmp_path):
    from types import SimpleNamespace

    from PIL import Image

    from genexplore.cli.explore_cmd import animation
    from genexplore.experiment.figures import MAX_FRAME_PIXELS

    cells = np.ones((3, 300, 2100), dtype=np.uint8)
    for k in range(3):  # frames that differ (identical ones may be merged in the GIF)
        cells[k, :, : 500 * (k + 1)] = 0
    log = SimpleNamespace(resolution_m=0.1, origin_m=(0.0, 0.0), frames={
        "cells": cells, "entropy": np.zeros_like(cells), "positions_m": np.full((3, 2, 2), 5.0)})
    path = animation(log, tmp_path / "a.gif")
    with Image.open(path) as img:
        assert max(img.size) <= MAX_FRAME_PIXELS and img.n_frames == 3
        assert img.size[0] > img.size[1]  # the map's aspect kept


@pytest.mark.slow  # loads maskgit and runs it beside the predictor: ~5-10 s
def test_a_sampler_setting_says_so_and_the_sampler_sees_the_map_at_its_cell_size(tmp_path, capsys, plan_yaml):
    out = tmp_path / "run"
    code, stdout, err = run(capsys, "explore", "--map", plan_yaml, "--reward", "generative-samples",
                            "--out", out, "--robots", "2", "--seed", "4", *FAST)
    assert code == 0, err
    assert "signal from 4 samples of maskgit" in stdout
    config = json.loads((out / "trial" / "log.json").read_text())["config"]
    assert config["sampler"] == "maskgit" and config["sampler_samples"] == 4
