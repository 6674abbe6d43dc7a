"""The experiment ``--out`` lock and the cleanup of a killed run's half-written trial folders."""

from __future__ import annotations

import pytest

from genexplore.core.fileio import LockedError, exclusive_lock
from genexplore.experiment import run as experiment
from genexplore.experiment.config import ExperimentConfig
from genexplore.experiment.run import run_experiment, trial_dir
from genexplore.mission import MissionConfig


def _config() -> ExperimentConfig:
    return ExperimentConfig(rewards=("visible",), trials=1,
                            mission=MissionConfig(predictor="prior", time_cap_s=5.0, dt_s=0.5))


@pytest.fixture
def no_trials(monkeypatch):
    """Run the resume path without running trials or drawing figures."""
    monkeypatch.setattr(experiment, "run_jobs", lambda *a, **k: iter(()))
    monkeypatch.setattr(experiment, "write_outputs", lambda out, config: [])


def test_a_second_run_on_the_same_out_is_refused_at_once(tmp_path, no_trials):
    out = tmp_path / "exp"
    with exclusive_lock(out / ".lock", "the other run"):
        with pytest.raises(LockedError, match=f"experiment folder {out} is being written by "
                                              "another process"):
            run_experiment(_config(), out, workers=1, progress=False)
    assert not (out / "experiment.json").exists()  # refused before it wrote anything
    run_experiment(_config(), out, workers=1, progress=False)  # the lock was released
    assert (out / "experiment.json").is_file()


def test_resume_removes_half_written_trial_folders(tmp_path, no_trials):
    out = tmp_path / "exp"
    run_experiment(_config(), out, workers=1, progress=False)
    stale = trial_dir(out, "visible", 0).parent / ".0.tmp-1234"  # TrialLog.save's temp name
    (stale / "series.parquet").parent.mkdir(parents=True)
    (stale / "series.parquet").write_bytes(b"half")
    kept = trial_dir(out, "visible", 3)
    kept.mkdir(parents=True)
    run_experiment(_config(), out, workers=1, progress=False)
    assert not stale.exists() and kept.is_dir()


def test_resume_removes_figures_a_killed_run_half_wrote(tmp_path, no_trials):
    out = tmp_path / "exp"
    run_experiment(_config(), out, workers=1, progress=False)
    leftovers = [out / ".results.png.k2j3x9qa.png", out / ".thresholds.md.a1b2c3d4.md"]
    for path in leftovers:
        path.write_bytes(b"half")
    keep = out / "notes.png"
    keep.write_bytes(b"mine")
    run_experiment(_config(), out, workers=1, progress=False)
    assert not any(p.exists() for p in leftovers) and keep.exists()
