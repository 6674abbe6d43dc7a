"""The experiment runner: outputs, determinism, resume after a kill, refusal of another config."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from genexplore.experiment import figures as figs
from genexplore.experiment.config import ExperimentConfig
from genexplore.experiment.run import is_finished, load_logs, run_experiment, run_one_trial, trial_dir
from genexplore.experiment.tables import threshold_rows
from genexplore.mission import SCORED_SIGNALS, MissionConfig, TrialLog
from tests.helpers.missions import TINY_TOWN


def _config(**kw) -> ExperimentConfig:
    mission = MissionConfig(predictor="prior", time_cap_s=10.0, dt_s=0.5, snapshot_coverages=(0.2, 0.3),
                            scored_signals=SCORED_SIGNALS)  # scoring is asked for
    base = dict(rewards=("visible", "generative"), trials=2, seed=7, mission=mission, town=TINY_TOWN,
                frame_period_s=5.0)
    base.update(kw)
    return ExperimentConfig(**base)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp")
    result = run_experiment(_config(), out, workers=1, progress=False)
    return out, result


def test_outputs_exist_and_are_listed(finished):
    out, result = finished
    names = {p.name for p in result.outputs}
    assert {"experiment.json", "results.png", "thresholds.csv", "thresholds.md", "thresholds_paired.csv",
            "uncertainty.csv", "uncertainty.md", "reliability.png", "figure_entropy.png",
            "animation.gif"} <= names
    for p in result.outputs:
        assert p.is_file() and p.stat().st_size > 0
    assert len(result.computed) == 4 and not result.skipped
    for reward in ("visible", "generative"):
        for i in range(2):
            assert is_finished(out, reward, i)


def test_same_map_and_starts_for_every_reward(finished):
    out, _ = finished
    logs = load_logs(out, _config())
    for i in range(2):
        a, b = logs["visible"][i], logs["generative"][i]
        assert np.array_equal(a.truth, b.truth)
        assert a.meta["starts_m"] == b.meta["starts_m"]
        assert a.meta["town"]["seed"] == [7, i]
    assert not np.array_equal(logs["visible"][0].truth, logs["visible"][1].truth)


def test_only_the_animated_trial_records_frames(finished):
    out, _ = finished
    logs = load_logs(out, _config())
    assert logs["generative"][0].frames is not None
    assert logs["generative"][1].frames is None and logs["visible"][0].frames is None


def test_trial_is_deterministic(finished):
    out, _ = finished
    again = run_one_trial(_config(), "visible", 1)
    assert again.equals(TrialLog.load(trial_dir(out, "visible", 1)))


def test_resume_recomputes_only_missing_trials(tmp_path, finished):
    import shutil

    src, _ = finished
    out = tmp_path / "copy"
    shutil.copytree(src, out)
    removed = trial_dir(out, "generative", 1)
    shutil.rmtree(removed)
    untouched = trial_dir(out, "visible", 0) / "log.json"
    stamp = untouched.stat().st_mtime_ns
    result = run_experiment(_config(), out, workers=1, progress=False)
    assert result.computed == [("generative", 1)]
    assert len(result.skipped) == 3
    assert untouched.stat().st_mtime_ns == stamp  # finished trials are not recomputed
    assert TrialLog.load(removed).equals(TrialLog.load(trial_dir(src, "generative", 1)))
    assert (out / "thresholds.csv").read_text() == (src / "thresholds.csv").read_text()


def test_half_written_trial_is_not_counted_as_finished(tmp_path):
    (trial_dir(tmp_path, "constant", 0)).mkdir(parents=True)  # a killed save leaves no log.json
    assert not is_finished(tmp_path, "constant", 0)


def test_different_config_into_same_folder_is_refused(finished):
    out, _ = finished
    other = _config(mission=dataclasses.replace(_config().mission, speed_mps=2.0))
    with pytest.raises(ValueError, match="different config.*speed_mps"):
        run_experiment(other, out, workers=1, progress=False)


def test_bad_options_refused_before_work(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        run_experiment(_config(), tmp_path / "x", backend="slurm")
    assert not (tmp_path / "x").exists()


def test_threshold_rows_report_times_and_paper(finished):
    out, _ = finished
    logs = load_logs(out, _config())
    rows = threshold_rows(logs)
    assert len(rows) == 2 * 9  # 2 rewards x (predicted observable, predicted all, observed) x 3
    for row in rows:
        assert 0 <= row["reached"] <= row["trials"] == 2
        if row["reached"]:
            assert row["q25_s"] <= row["median_s"] <= row["q75_s"]
    paper = [r for r in rows if r["reward"] == "visible" and r["threshold_pct"] == 99.8]
    assert paper[0]["paper_s"] == 238.0 and paper[0]["paper_iqr"] == "204-257"
    table = (out / "thresholds.md").read_text()
    assert "| visible | predicted-map accuracy | 99.8 % |" in table


def test_time_to_reach_and_resampling(finished):
    out, _ = finished
    log = load_logs(out, _config())["visible"][0]
    first = float(log.series["explored"].iloc[2])
    assert log.time_to_reach("explored", first) <= float(log.series["time_s"].iloc[2])
    assert math.isnan(log.time_to_reach("explored", 1.1))
    times = np.array([0.0, 1.0, 2.5, 100.0])
    values = figs.resample(log, "explored", times)
    assert values[0] == values[1] == log.series["explored"].iloc[0]
    assert values[-1] == log.series["explored"].iloc[-1]  # held after the trial ends


def test_uncertainty_table_scores_every_trial_level_and_signal(finished):
    import pandas as pd

    from genexplore.experiment.uncertainty import COLUMNS, score_experiment

    out, _ = finished
    frame = pd.read_csv(out / "uncertainty.csv", dtype={"level": str}, keep_default_na=False,
                        na_values=[""])
    logs = load_logs(out, _config())
    assert list(frame.columns) == list(COLUMNS)
    expected = sum(1 + sum(k.startswith("signal/") for k in snap)  # the driver and each signal
                   for runs in logs.values() for log in runs for snap in log.snapshots.values())
    assert expected > 0 and len(frame) == expected
    assert set(frame["setting"]) == {"visible", "generative"} and set(frame["trial"]) == {0, 1}
    assert set(frame["level"]) <= {"0.20", "0.30"}
    oracle = frame[frame["signal"] == "oracle"]
    assert len(oracle) and (oracle["note"] == "ground-truth upper bound").all()
    assert np.allclose(oracle["auroc"].dropna(), 1.0)  # the oracle is the error itself
    again, _ = score_experiment(logs)
    assert np.allclose(again["auroc"].to_numpy(float), frame["auroc"].to_numpy(float), equal_nan=True)
    text = (out / "uncertainty.md").read_text()
    assert "| visible | oracle (ground-truth upper bound) |" in text and "ECE pooled" in text


def test_thresholds_hold_the_paired_comparison(finished):
    import pandas as pd

    out, _ = finished
    paired = pd.read_csv(out / "thresholds_paired.csv")
    assert len(paired) == 9  # one pair x 9 thresholds
    assert set(zip(paired["reward_a"], paired["reward_b"])) == {("visible", "generative")}
    assert (paired["towns"] == 2).all() and (paired["n"] <= 2).all()
    assert paired["wilcoxon_p"].isna().all() and (paired["wilcoxon_note"] == "n < 6").all()
    assert "## Paired comparisons between rewards" in (out / "thresholds.md").read_text()


@pytest.mark.slow
def test_results_do_not_depend_on_the_number_of_workers(tmp_path):
    cfg = _config(rewards=("constant",), mission=dataclasses.replace(_config().mission, time_cap_s=5.0))
    run_experiment(cfg, tmp_path / "par", workers=2, progress=False)
    run_experiment(cfg, tmp_path / "ser", workers=1, progress=False)
    par, ser = load_logs(tmp_path / "par", cfg), load_logs(tmp_path / "ser", cfg)
    assert len(par["constant"]) == 2
    assert all(a.equals(b) for a, b in zip(par["constant"], ser["constant"]))


@pytest.mark.slow
def test_ray_backend_gives_the_same_trials(tmp_path):
    pytest.importorskip("ray")
    cfg = _config(rewards=("constant",), mission=dataclasses.replace(_config().mission, time_cap_s=5.0))
    run_experiment(cfg, tmp_path / "ray", workers=2, backend="ray", progress=False)
    run_experiment(cfg, tmp_path / "ser", workers=1, progress=False)
    ray_logs, ser = load_logs(tmp_path / "ray", cfg), load_logs(tmp_path / "ser", cfg)
    assert len(ray_logs["constant"]) == 2
    assert all(a.equals(b) for a, b in zip(ray_logs["constant"], ser["constant"]))
