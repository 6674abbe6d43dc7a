"""The one trial-log reader refuses a tampered folder: each damage is one DataError line naming
the file and the field, and ``export mcap`` / ``replay`` write nothing for it."""

from __future__ import annotations

import zipfile

import numpy as np
import pandas as pd
import pytest

from genexplore.core.errors import DataError
from genexplore.mission import TrialLog
from tests.helpers.cli import one_line_error, run_cli
from tests.helpers.files import npy_header


@pytest.fixture(scope="module")
def saved(log, tmp_path_factory):
    assert log.frames is not None and log.snapshots
    assert len(next(iter(log.snapshots.values()))["tasks_m"])  # a task to damage
    return log.save(tmp_path_factory.mktemp("trial") / "trial")


def _arrays(folder):
    with np.load(folder / "arrays.npz", allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _copy(saved, tmp_path):
    import shutil

    return shutil.copytree(saved, tmp_path / "tampered")


def _edit_arrays(folder, edit):
    arrays = _arrays(folder)
    edit(arrays)
    np.savez_compressed(folder / "arrays.npz", **arrays)


def _edit_series(folder, edit):
    series = pd.read_parquet(folder / "series.parquet")
    edit(series).to_parquet(folder / "series.parquet", index=False)


def _set(key, make):
    def edit(arrays):
        arrays[key] = make(arrays[key])
    return edit


def _nan_at(index):
    def make(a):
        a = a.astype(np.float64 if a.dtype == np.float64 else a.dtype, copy=True)
        a[index] = np.nan
        return a
    return make


SNAP = "snap/0.20"
ARRAY_DAMAGE = {
    "nan-pose": (_set("trajectory_m", _nan_at((3, 0, 0))), "array trajectory_m holds NaN"),
    "string-pose": (_set("trajectory_m", lambda a: a.astype(str)), "array trajectory_m has dtype <U"),
    "truth-9": (_set("truth", lambda a: np.where(a == 2, 9, a).astype(np.uint8)),
                "array truth holds cell value 9; the cell states are 0 (unknown), 1 (free) and 2"),
    "team-map-shape": (_set("team_map", lambda a: a[:-3]), "array team_map has shape (57, 60)"),
    "time-steps": (_set("trajectory_time_s", lambda a: a[:-1]), "array trajectory_time_s has shape"),
    "one-d-trajectory": (_set("trajectory_m", lambda a: a[:, 0, 0].copy()),
                         "array trajectory_m has shape (41,); it must be [steps >= 1, robots >= 1, 2]"),
    "empty-truth": (_set("truth", lambda a: np.zeros((0, 0), np.uint8)), "array truth has shape (0, 0)"),
    "nan-frame-time": (_set("frames/time_s", _nan_at(1)), "array frames/time_s holds NaN"),
    "nan-task": (_set(f"{SNAP}/tasks_m", _nan_at((0, 1))), f"array {SNAP}/tasks_m holds NaN"),
    "snapshot-prediction-shape": (_set(f"{SNAP}/prediction", lambda a: a[:, :7]),
                                  f"array {SNAP}/prediction has shape (60, 7)"),
    "snapshot-step": (_set(f"{SNAP}/step", lambda a: np.int64(10**6)), f"array {SNAP}/step is 1000000"),
    "frame-positions": (_set("frames/positions_m", lambda a: a[:, :1]), "array frames/positions_m has shape"),
    "prediction-rows": (_set("pred/row", lambda a: a[::-1].copy()), "array pred/row must be increasing"),
    "prediction-shape": (_set("pred/delta", lambda a: a[:-1]), "array pred/delta has shape"),
}


@pytest.mark.parametrize("name", list(ARRAY_DAMAGE))
def test_tampered_arrays_are_one_line_naming_file_and_field(saved, tmp_path, name):
    edit, needle = ARRAY_DAMAGE[name]
    folder = _copy(saved, tmp_path)
    _edit_arrays(folder, edit)
    with pytest.raises(DataError) as info:
        TrialLog.load(folder)
    text = str(info.value)
    assert text.startswith(f"{folder / 'arrays.npz'}: ") and needle in text and "\n" not in text


SERIES_DAMAGE = {
    "empty": (lambda s: s.iloc[:0], "the series has no rows"),
    "string-column": (lambda s: s.assign(explored=s["explored"].astype(str)),
                      "column explored holds str values, not numbers"),
    "nan-time": (lambda s: s.assign(time_s=np.r_[s["time_s"].to_numpy()[:-1], np.nan]),
                 "column time_s holds NaN"),
    "nan-position": (lambda s: s.assign(x_0=np.nan), "column x_0 holds NaN"),
    "missing-column": (lambda s: s.drop(columns=["n_tasks"]), "column n_tasks is missing"),
}


@pytest.mark.parametrize("name", list(SERIES_DAMAGE))
def test_tampered_series_is_one_line_naming_file_and_column(saved, tmp_path, name):
    edit, needle = SERIES_DAMAGE[name]
    folder = _copy(saved, tmp_path)
    _edit_series(folder, edit)
    with pytest.raises(DataError, match=r"series\.parquet: ") as info:
        TrialLog.load(folder)
    assert needle in str(info.value)


def test_a_map_frame_that_is_not_numbers_names_the_field(saved, tmp_path):
    import json

    folder = _copy(saved, tmp_path)
    payload = json.loads((folder / "log.json").read_text())
    payload["meta"]["resolution_m"] = "0.5"
    (folder / "log.json").write_text(json.dumps(payload))
    with pytest.raises(DataError, match=r"log\.json: field meta\.resolution_m must be a positive number"):
        TrialLog.load(folder)


def test_a_header_claiming_a_huge_array_is_refused_before_it_is_allocated(saved, tmp_path):
    from tests.helpers.files import peak_bytes

    folder = _copy(saved, tmp_path)
    with zipfile.ZipFile(saved / "arrays.npz") as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    members["trajectory_m.npy"] = npy_header((10**6, 30, 2), np.float32) + bytes(64)  # 240 MB declared
    with zipfile.ZipFile(folder / "arrays.npz", "w", zipfile.ZIP_DEFLATED) as zf:
        for n, data in members.items():
            zf.writestr(n, data)

    def load():
        with pytest.raises(DataError, match=r"arrays\.npz: array trajectory_m is truncated or damaged"):
            TrialLog.load(folder)

    # far below the 240 MB declared (the JSON reader reserves its 64 MB bound up front)
    assert peak_bytes(load) < 100 << 20


def test_the_intact_log_reads_and_round_trips(log, saved):
    back = TrialLog.load(saved)
    assert back.equals(log)


@pytest.mark.parametrize("command", ["export", "replay"])
@pytest.mark.parametrize("name", ["nan-pose", "truth-9", "one-d-trajectory", "nan-task", "empty"])
def test_export_and_replay_refuse_a_tampered_folder_and_write_nothing(saved, tmp_path, capsys, command, name):
    if command == "export":
        pytest.importorskip("mcap_ros2", reason="needs the ros extra (mcap, mcap-ros2-support)")
    folder = _copy(saved, tmp_path)
    if name in ARRAY_DAMAGE:
        edit, needle = ARRAY_DAMAGE[name]
        _edit_arrays(folder, edit)
    else:
        edit, needle = SERIES_DAMAGE[name]
        _edit_series(folder, edit)
    out = tmp_path / ("out.mcap" if command == "export" else "out.html")
    argv = ("export", "mcap") if command == "export" else ("replay",)
    code, _, err = run_cli(capsys, *argv, folder, "--out", out)
    line = one_line_error(err)
    assert code == 2 and needle in line and str(folder) in line
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
