"""Every prediction step's prediction is in the trial log (quantised to uint8, stored where it
changed, as differences), so that a replay or a recording can follow the run rather than jump
between the few snapshots."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.mission import TrialLog
from genexplore.mission.log import TrialRecorder, prediction_deltas, prediction_maps, quantise_prediction
from tests.helpers.missions import tiny_trial


@pytest.fixture(scope="module")
def recorded():
    """The tiny trial, and the prediction the mission handed the recorder at each row."""
    import genexplore.mission.loop as loop

    seen: list[np.ndarray] = []

    class Spy(TrialRecorder):
        def record(self, *args, prediction=None, **kwargs):
            seen.append(np.array(prediction, dtype=np.float64, copy=True))
            return super().record(*args, prediction=prediction, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(loop, "TrialRecorder", Spy)
    try:
        log = tiny_trial()
    finally:
        mp.undo()
    return log, seen


def test_every_row_has_the_prediction_of_its_step(recorded):
    log, seen = recorded
    p = log.predictions
    assert len(seen) == len(log.series) and len(p["row"]) > len(log.snapshots)
    shown = np.searchsorted(p["row"], np.arange(len(log.series)), side="right") - 1
    for r, pred in enumerate(seen):
        assert np.array_equal(p["maps"][shown[r]], quantise_prediction(pred)), f"row {r}"
    # stored only where it changed
    assert all(not np.array_equal(a, b) for a, b in zip(p["maps"][1:], p["maps"][:-1]))
    assert np.array_equal(p["time_s"], log.series["time_s"].to_numpy()[p["row"]])


def test_the_snapshots_predictions_are_among_them(recorded):
    log, _ = recorded
    times, maps = log.prediction_steps()
    for snap in log.snapshots.values():
        k = int(np.searchsorted(times, float(snap["time_s"]) + 1e-9)) - 1
        assert np.array_equal(maps[k], quantise_prediction(snap["prediction"]))


def test_quantisation_keeps_the_accuracy_threshold():
    p = np.r_[np.linspace(0, 1, 100_001), 0.5, np.nextafter(0.5, 0), np.nextafter(0.5, 1), -0.2, 1.3]
    q = quantise_prediction(p)
    assert q.dtype == np.uint8
    assert np.array_equal(q >= 128, np.clip(p, 0, 1) >= 0.5)
    assert np.abs(q / 255 - np.clip(p, 0, 1)).max() <= 0.5 / 255 + 1e-12


def test_deltas_round_trip_modulo_256():
    rng = np.random.default_rng(0)
    maps = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    stored = prediction_deltas(maps)
    assert np.array_equal(stored[0], maps[0]) and np.array_equal(prediction_maps(stored), maps)


def test_saved_and_read_back(recorded, tmp_path):
    log, _ = recorded
    folder = log.save(tmp_path / "t")
    with np.load(folder / "arrays.npz") as data:
        assert data["pred/delta"].dtype == np.uint8 and data["pred/row"].dtype == np.int32
        assert np.array_equal(prediction_maps(data["pred/delta"]), log.predictions["maps"])
    back = TrialLog.load(folder)
    assert back.equals(log)
    for key in ("maps", "row", "time_s"):
        assert np.array_equal(back.predictions[key], log.predictions[key])


def test_a_log_of_older_code_falls_back_to_the_snapshots(recorded, tmp_path):
    import dataclasses

    log, _ = recorded
    old = dataclasses.replace(log, predictions=None).save(tmp_path / "old")
    with np.load(old / "arrays.npz") as data:
        assert not [k for k in data.files if k.startswith("pred/")]
    back = TrialLog.load(old)
    assert back.predictions is None
    times, maps = back.prediction_steps()
    assert list(times) == [float(s["time_s"]) for s in log.snapshots.values()] and len(maps) == len(times)
