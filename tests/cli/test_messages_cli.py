"""Messages that name the file or the option the user gave: the team's starts on a small map
(what to change, not an internal field), a mission field under the option that set it, a
checkpoint's mismatched weights under their folder, a level missing from a named store, and OS
errors under the output path rather than a hidden temporary file."""

from __future__ import annotations

import errno

import numpy as np
import pytest

from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid
from genexplore.world.mapio import save_map
from tests.helpers.cli import one_line_error, run_cli


@pytest.fixture()
def small_room(tmp_path):
    """A walled 3 m x 3 m room at 0.1 m: no room for 30 starts 2 m apart."""
    cells = np.full((30, 30), FREE, dtype=np.uint8)
    cells[:2], cells[-2:], cells[:, :2], cells[:, -2:] = OCCUPIED, OCCUPIED, OCCUPIED, OCCUPIED
    return save_map(tmp_path / "room.yaml", OccupancyGrid(cells, 0.1, (0.0, 0.0)))


def test_too_many_robots_for_the_map_says_what_to_change(small_room, tmp_path, capsys):
    code, _, err = run_cli(capsys, "explore", "--map", small_room, "--out", tmp_path / "out", "--robots", "30",
                           "--predictor", "prior", "--no-progress")
    line = one_line_error(err)
    assert code == 2 and str(small_room) in line
    assert "start_spacing_m" not in line  # not an option of explore
    assert "--robots" in line and "--start" in line and "30 cells 2 m apart" in line
    assert not (tmp_path / "out").exists()


def test_a_mission_field_is_named_by_its_option(small_room, tmp_path, capsys):
    code, _, err = run_cli(capsys, "explore", "--map", small_room, "--out", tmp_path / "out",
                           "--robot-radius-m", "50", "--predictor", "prior", "--no-progress")
    line = one_line_error(err)
    assert code == 2 and line.startswith("error: --robot-radius-m: robot_radius_m must be")


def test_experiment_names_the_option_of_a_mission_field(tmp_path, capsys):
    code, _, err = run_cli(capsys, "experiment", "--out", tmp_path / "exp", "--rewards", "constant",
                           "--speed-mps", "-1", "--no-progress")
    line = one_line_error(err)
    assert code == 2 and line.startswith("error: --speed-mps: speed_mps")


def test_options_named_leaves_other_fields_alone():
    from genexplore.cli.experiment_cmd import options_named
    from genexplore.core.errors import InputError

    with pytest.raises(InputError, match=r"^dt_s_other must"), options_named({"dt_s": "--dt-s"}):
        raise InputError("dt_s_other must be positive")
    with pytest.raises(InputError, match=r"^--dt-s: dt_s must"), options_named({"dt_s": "--dt-s"}):
        raise InputError("dt_s must be positive")


def test_mismatched_weights_name_the_checkpoint_folder(tmp_path):
    pytest.importorskip("torch")
    import json

    from genexplore.core.errors import InputError
    from genexplore.predictors import make_predictor
    from genexplore.predictors.base import MapPredictor
    from tests.helpers.predictors import TINY_LAMA

    folder = make_predictor("lama", **TINY_LAMA).save_pretrained(tmp_path / "ckpt")
    cfg = json.loads((folder / "config.json").read_text())
    cfg["config"]["base_channels"] = 8  # the weights no longer fit the config
    (folder / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(InputError, match=rf"^checkpoint {folder}: lama weights do not match its config"):
        MapPredictor.from_pretrained(folder)


def test_a_missing_level_names_the_store(tmp_path):
    from genexplore.datagen.store import SnapshotStore, StoreWriter
    from tests.helpers.store import ATTRS, block, layout

    path = tmp_path / "ds.zarr"
    with StoreWriter.open_or_create(path, [layout("test", 1, 2)], ATTRS) as writer:
        writer.write_map("test", block(0))
    with pytest.raises(ValueError, match=rf"^dataset store {path}: level 0.3 is not stored in split 'test'"):
        SnapshotStore.open(path).index("test", levels=[0.3])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from tests.helpers.missions import tiny_trial

    return tiny_trial(frame_period_s=0.0).save(tmp_path_factory.mktemp("trial") / "run")


@pytest.mark.parametrize("command", ["replay", "export"])
def test_an_output_that_is_a_folder_is_named_not_a_temporary(run_dir, tmp_path, capsys, command):
    if command == "export":
        pytest.importorskip("mcap_ros2", reason="needs the ros extra (mcap, mcap-ros2-support)")
    out = tmp_path / "taken"
    out.mkdir()
    argv = ("replay",) if command == "replay" else ("export", "mcap")
    code, _, err = run_cli(capsys, *argv, run_dir, "--out", out)
    line = one_line_error(err)
    assert code == 2 and f"output file {out} is a folder" in line and ".taken." not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_an_os_error_while_writing_names_the_output_file(run_dir, tmp_path, monkeypatch):
    from genexplore.interfaces import replay

    def full(self, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(replay.Path, "write_text", full)
    out = tmp_path / "page.html"
    with pytest.raises(OSError) as info:
        replay.write_replay(run_dir, out)
    assert str(info.value) == f"[Errno {errno.ENOSPC}] cannot write the replay page {out}: No space left on device"
    assert list(tmp_path.iterdir()) == []


def test_an_os_error_while_saving_a_trial_log_names_its_folder(tmp_path, monkeypatch):
    from tests.helpers.missions import tiny_trial

    log = tiny_trial(frame_period_s=0.0)

    def denied(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / ".trial.tmp-1" / "arrays.npz"))

    monkeypatch.setattr(np, "savez_compressed", denied)
    with pytest.raises(PermissionError) as info:
        log.save(tmp_path / "trial")
    assert f"cannot write the trial log {tmp_path / 'trial'}: Permission denied" in str(info.value)
    assert ".tmp-" not in str(info.value) and list(tmp_path.iterdir()) == []


def test_empty_names_are_refused_in_one_line(tmp_path, capsys, monkeypatch):
    from tests.helpers.cli import one_line_error, run_cli

    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.npy").write_bytes(b"")  # a map file in the current folder must not be picked up
    code, _, err = run_cli(capsys, "experiment", "--maps", "", "--out", tmp_path / "o")
    assert code != 0 and "map files: the name is empty" in one_line_error(err)
    code, _, err = run_cli(capsys, "replay", tmp_path, "--out", "")
    assert code != 0 and "--out: the name is empty" in one_line_error(err)


def test_a_killed_sweep_leaves_no_half_written_figure(tmp_path, monkeypatch):
    import dataclasses

    from genexplore.experiment import sweep as sweep_mod
    from genexplore.experiment.config import ExperimentConfig
    from genexplore.mission import MissionConfig

    out = tmp_path / "sweep"
    out.mkdir()
    leftover = out / ".team_size.png.k2j3x9qa.png"
    leftover.write_bytes(b"half a png")
    config = ExperimentConfig(rewards=("constant",), trials=1, mission=MissionConfig(predictor="prior",
                                                                                      time_cap_s=1.0))
    monkeypatch.setattr(sweep_mod, "run_experiment", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("stop")))
    try:
        sweep_mod.run_sweep(dataclasses.replace(config), [1, 2], out, workers=1)
    except RuntimeError:
        pass
    assert not leftover.exists()
