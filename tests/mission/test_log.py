"""TrialLog persistence: a damaged or incomplete log folder is refused with one line."""

from __future__ import annotations

import pytest

from genexplore.core.errors import DataError
from genexplore.mission import TrialLog


@pytest.fixture()
def saved(log, tmp_path):
    return log.save(tmp_path / "trial")


def test_missing_arrays_is_named(saved):
    (saved / "arrays.npz").unlink()
    with pytest.raises(DataError, match="arrays.npz is missing"):
        TrialLog.load(saved)


def test_truncated_arrays_is_refused(saved):
    data = (saved / "arrays.npz").read_bytes()
    (saved / "arrays.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match="arrays.npz is not a readable .npz archive"):
        TrialLog.load(saved)


def test_damaged_series_is_refused(saved):
    (saved / "series.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(DataError, match="series.parquet: damaged"):
        TrialLog.load(saved)


def test_broken_json_is_refused(saved):
    (saved / "log.json").write_bytes(b"\xff\xfe{")
    with pytest.raises(DataError, match="log.json is not UTF-8"):
        TrialLog.load(saved)


def test_recorder_rows_match_metric_columns(log):
    from genexplore.mission import METRIC_COLUMNS, SERIES_COLUMNS

    assert list(log.series.columns[: len(SERIES_COLUMNS)]) == list(SERIES_COLUMNS)
    assert set(METRIC_COLUMNS) <= set(SERIES_COLUMNS)


def test_a_log_from_before_the_signals_reads_as_what_it_ran(log, tmp_path):
    import json

    folder = log.save(tmp_path / "old")
    payload = json.loads((folder / "log.json").read_text())
    payload["format"] = "genexplore-trial-v1"
    for key in ("reward_fallback_weight", "augment", "scored_signals"):
        payload["config"].pop(key)
    payload["config"]["entropy"].pop("signal")
    (folder / "log.json").write_text(json.dumps(payload))
    old = TrialLog.load(folder)
    assert old.config.entropy.signal == "paper" and old.config.reward_fallback_weight == 0.0
    assert old.config.scored_signals == ()
