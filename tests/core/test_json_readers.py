"""Every reader of a JSON part or an ``.npz`` of arrays that sits on core.fileio turns a document
nested too deep, or an array header the file cannot fill, into one error line (a
``DataError``, an ``InputError``), never a ``RecursionError`` or a ``MemoryError``."""

from __future__ import annotations

import io
import json
import shutil
import zipfile

import numpy as np
import pytest

from genexplore.core.errors import DataError
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid


def _deep(depth: int) -> str:
    return "[" * depth + "]" * depth


@pytest.fixture(scope="module")
def saved_log(tmp_path_factory):
    from genexplore.mission import MissionConfig, run_trial

    cells = np.full((24, 24), FREE, np.uint8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCCUPIED
    config = MissionConfig(n_robots=2, predictor="prior", reward="constant", start="region", time_cap_s=3.0)
    log = run_trial(OccupancyGrid(cells, 0.5), config, np.random.default_rng(0))
    return log.save(tmp_path_factory.mktemp("log") / "trial")


@pytest.mark.parametrize("depth", [100_000, 200])
def test_trial_log_json_nested_too_deep_is_a_data_error(saved_log, tmp_path, depth):
    from genexplore.mission import TrialLog

    folder = shutil.copytree(saved_log, tmp_path / "trial")
    payload = json.loads((folder / "log.json").read_text())
    payload["meta"]["deep"] = "@"
    (folder / "log.json").write_text(json.dumps(payload).replace('"@"', _deep(depth)))
    with pytest.raises(DataError, match=r"^trial log .*log.json is nested more than 64 levels deep$"):
        TrialLog.load(folder)
    assert TrialLog.load(saved_log).truth.shape == (24, 24)  # the intact log still reads


def test_trial_log_arrays_with_a_header_beyond_the_file_are_a_data_error(saved_log, tmp_path):
    from genexplore.mission import TrialLog

    folder = shutil.copytree(saved_log, tmp_path / "trial")
    with zipfile.ZipFile(saved_log / "arrays.npz") as zf:
        members = {name: zf.read(name) for name in zf.namelist()}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|V100000", "fortran_order": False, "shape": (5000, 5000)})
    members["truth.npy"] = buf.getvalue() + bytes(64)  # 2.3 TiB declared: a MemoryError once
    with zipfile.ZipFile(folder / "arrays.npz", "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    with pytest.raises(DataError, match=r"arrays.npz: array truth has dtype \|V100000; a trial log holds "
                                        r"uint8 numbers there") as info:
        TrialLog.load(folder)
    assert "\n" not in str(info.value)


def test_a_training_checkpoint_state_nested_too_deep_is_a_data_error(tmp_path):
    torch = pytest.importorskip("torch")
    from safetensors.torch import save_file

    from genexplore.predictors.train_state import STATE_FORMAT, load_state

    path = tmp_path / "checkpoint.safetensors"
    save_file({"model/w": torch.zeros(2)}, str(path),
              metadata={"format": STATE_FORMAT, "state": '{"step": ' + _deep(100_000) + "}"})
    with pytest.raises(DataError, match=r"^training checkpoint .*checkpoint.safetensors: its state is nested "
                                        r"more than 64 levels deep$"):
        load_state(path)
    save_file({"model/w": torch.zeros(2)}, str(path), metadata={"format": STATE_FORMAT, "state": "{not json"})
    with pytest.raises(DataError, match=r"its state is not valid JSON"):
        load_state(path)

