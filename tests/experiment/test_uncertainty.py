"""Scores of uncertainty signals against the prediction's errors, on hand-built trial logs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from genexplore.core.errors import DataError
from genexplore.experiment import uncertainty as unc
from genexplore.uncertainty.scores import calibration
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, observable_mask


def _truth() -> np.ndarray:
    """12 x 12: free, with a 4 x 4 building (its 2 x 2 core is not observable)."""
    truth = np.full((12, 12), FREE, dtype=np.uint8)
    truth[4:8, 4:8] = OCCUPIED
    return truth


def _log(seed: int = 0, *, driver: str = "stream", trial: int | None = None, with_samples: bool = True):
    """A trial-log-like object with one snapshot level: the left half known, a prediction with
    a few wrong cells among the unknown ones (and one wrong known cell, which must not count)."""
    rng = np.random.default_rng(seed)
    truth = _truth()
    cells = truth.copy()
    cells[:, 6:] = UNKNOWN
    occupied = truth == OCCUPIED
    prediction = np.where(occupied, 0.8, 0.1).astype(np.float32)
    flip = rng.random(truth.shape) < 0.2
    flip[0, 0] = True  # a known cell: wrong, but not scored
    prediction[flip] = 1.0 - prediction[flip]
    wrong = (prediction >= 0.5) != occupied
    snap = {
        "cells": cells, "prediction": prediction, "entropy": wrong.astype(np.float32),
        "signal/exact": wrong.astype(np.float32), "signal/negated": -wrong.astype(np.float32),
        "signal/constant": np.full(truth.shape, 0.5, np.float32),
        "signal/oracle": wrong.astype(np.float32),
        "explored": np.float64(0.5), "time_s": np.float64(10.0),
    }
    if with_samples:
        snap["signal/samples"] = rng.random(truth.shape).astype(np.float32)
    meta = {} if trial is None else {"town": {"seed": [7, trial]}}
    return SimpleNamespace(truth=truth, snapshots={"0.50": snap}, meta=meta,
                           config=SimpleNamespace(entropy=SimpleNamespace(signal=driver)))


def _expected_mask(log) -> tuple[np.ndarray, np.ndarray]:
    snap = log.snapshots["0.50"]
    mask = (snap["cells"] == UNKNOWN) & observable_mask(log.truth)
    wrong = (snap["prediction"] >= 0.5) != (log.truth == OCCUPIED)
    return mask, wrong


def test_known_answers_perfect_negated_and_constant_signals():
    log = _log()
    rows = {r["signal"]: r for r in unc.score_trial(log, setting="s", trial=3)}
    mask, wrong = _expected_mask(log)
    n, n_wrong = int(mask.sum()), int((wrong & mask).sum())
    assert 0 < n_wrong < n
    assert mask.sum() < (log.snapshots["0.50"]["cells"] == UNKNOWN).sum()  # the core is left out
    assert rows["exact"]["auroc"] == pytest.approx(1.0) and rows["exact"]["ap"] == pytest.approx(1.0)
    assert rows["negated"]["auroc"] == pytest.approx(0.0)
    assert rows["constant"]["auroc"] == pytest.approx(0.5)
    assert rows["constant"]["ap"] == pytest.approx(n_wrong / n)  # a random signal's AP
    assert rows["driver"]["auroc"] == pytest.approx(1.0) and rows["driver"]["driver_signal"] == "stream"
    for r in rows.values():
        assert (r["n_cells"], r["n_wrong"], r["setting"], r["trial"], r["level"]) == (n, n_wrong, "s", 3, "0.50")
        assert r["prevalence"] == pytest.approx(n_wrong / n)
    assert rows["oracle"]["note"] == unc.ORACLE_NOTE and rows["exact"]["note"] == ""
    expected_ece = calibration(log.snapshots["0.50"]["prediction"], log.truth == OCCUPIED, mask)["ece"]
    assert rows["exact"]["ece"] == pytest.approx(expected_ece)


def test_driver_oracle_is_labelled_as_an_upper_bound():
    rows = {r["signal"]: r for r in unc.score_trial(_log(driver="oracle"))}
    assert rows["driver"]["note"] == unc.ORACLE_NOTE
    assert "upper bound" in unc.signal_label("driver", "oracle")
    assert "upper bound" in unc.signal_label("oracle")
    assert unc.signal_label("predictive") == "predictive"


def test_missing_samples_signal_is_skipped_and_bad_shapes_refused():
    rows = unc.score_trial(_log(with_samples=False))
    assert "samples" not in {r["signal"] for r in rows}
    bad = _log()
    bad.snapshots["0.50"]["signal/exact"] = np.zeros((3, 3), np.float32)
    with pytest.raises(DataError, match="signal exact"):
        unc.score_trial(bad)
    bad = _log()
    del bad.snapshots["0.50"]["prediction"]
    with pytest.raises(DataError, match="prediction"):
        unc.score_trial(bad)


def test_score_experiment_pools_calibration_and_pairs_trial_indices():
    logs = {"a": [_log(0, trial=0), _log(1, trial=2)], "b": [_log(2)]}
    frame, cal = unc.score_experiment(logs)
    assert list(frame.columns) == list(unc.COLUMNS)
    assert sorted(set(frame[frame.setting == "a"]["trial"])) == [0, 2]  # from the town seed
    assert set(frame[frame.setting == "b"]["trial"]) == {0}  # no seed: the position
    assert len(frame) == 3 * 6  # 3 trials x (driver + 5 signals)
    per = cal.per_trial
    assert len(per) == 3
    pooled = cal.pooled[("a", "0.50")]
    singles = [unc.calibrate_trial(log)["0.50"] for log in logs["a"]]
    assert pooled["n"] == sum(c["n"] for c in singles)
    masks = [_expected_mask(log)[0] for log in logs["a"]]  # the two maps side by side
    joined = calibration(np.concatenate([log.snapshots["0.50"]["prediction"] for log in logs["a"]], axis=1),
                         np.concatenate([log.truth == OCCUPIED for log in logs["a"]], axis=1),
                         np.concatenate(masks, axis=1))
    assert pooled["ece"] == pytest.approx(joined["ece"])
    assert np.array_equal(pooled["counts"], singles[0]["counts"] + singles[1]["counts"])


def test_bootstrap_interval_is_seeded_and_brackets_the_mean():
    values = np.array([0.61, 0.72, 0.55, 0.80, 0.67, 0.70])
    lo, hi = unc.bootstrap_interval(values)
    assert (lo, hi) == unc.bootstrap_interval(values)  # fixed seed: the same every time
    assert lo < values.mean() < hi and values.min() <= lo and hi <= values.max()
    assert unc.bootstrap_interval(values, seed=1) != (lo, hi)
    assert all(math.isnan(v) for v in unc.bootstrap_interval([0.5, math.nan]))
    assert unc.bootstrap_interval([2.0, 2.0, 2.0]) == (2.0, 2.0)
    mlo, mhi = unc.bootstrap_interval(values, np.median)
    assert mlo <= np.median(values) <= mhi


def test_markdown_summarizes_per_setting_signal_and_level():
    logs = {"a": [_log(0, trial=0), _log(1, trial=1)]}
    frame, cal = unc.score_experiment(logs)
    summary = unc.summarize(frame)
    exact = summary[summary.signal == "exact"].iloc[0]
    assert exact.auroc == pytest.approx(1.0) and exact.trials == 2
    constant = summary[summary.signal == "constant"].iloc[0]
    assert constant.ap == pytest.approx(frame[frame.signal == "constant"]["prevalence"].mean())
    text = unc.uncertainty_markdown(frame, cal)
    assert "| a | oracle (ground-truth upper bound) | 50 % | 2/2 | 1.000 |" in text
    assert "| a | driver (stream) |" in text
    assert "ECE pooled" in text and f"| a | 50 % | 2 | {cal.pooled[('a', '0.50')]['n']} |" in text


def test_write_uncertainty_files(tmp_path):
    import pandas as pd

    logs = {"a": [_log(0, trial=0)], "b": [_log(0, trial=0, driver="paper")]}
    paths = unc.write_uncertainty(logs, tmp_path)
    assert [p.name for p in paths] == ["uncertainty.csv", "uncertainty.md", "reliability.png"]
    assert all(p.is_file() and p.stat().st_size > 0 for p in paths)
    frame = pd.read_csv(paths[0], dtype={"level": str})
    assert len(frame) == 2 * 6 and set(frame["setting"]) == {"a", "b"}
    assert "| b | driver (paper) |" in paths[1].read_text()


def test_no_snapshot_gives_an_empty_table(tmp_path):
    log = _log()
    log.snapshots = {}
    frame, cal = unc.score_experiment({"a": [log]})
    assert frame.empty and not cal.pooled
    assert "nothing to score" in unc.uncertainty_markdown(frame, cal)
    assert unc.write_uncertainty({"a": [log]}, tmp_path)[2].is_file()


def test_trial_index_reads_the_town_seed_and_survives_a_map_trial():
    from types import SimpleNamespace

    from genexplore.experiment.uncertainty import trial_index

    assert trial_index(SimpleNamespace(meta={"town": {"seed": [0, 7]}}), 2) == 7
    # a trial on a user map has no town: the position is the index
    assert trial_index(SimpleNamespace(meta={"town": None}), 3) == 3
    assert trial_index(SimpleNamespace(meta={}), 4) == 4
