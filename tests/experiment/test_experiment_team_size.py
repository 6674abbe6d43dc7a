"""The team-size sweep's statistics, table and figure, on hand-built trial logs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from genexplore.experiment import figures as figs
from genexplore.mission import MissionConfig, TrialLog


def _log(trial: int, t_explored_90: float) -> TrialLog:
    """A log whose explored fraction jumps to 95 % at ``t_explored_90`` s (never if NaN)."""
    times = np.arange(0.0, 101.0, 2.5)
    reached = times >= (t_explored_90 if math.isfinite(t_explored_90) else np.inf)
    explored = np.where(reached, 0.95, 0.5)
    series = pd.DataFrame({"time_s": times, "explored": explored, "pred_acc_observable": explored,
                           "pred_acc_all": explored, "obs_acc_observable": explored, "obs_acc_all": explored,
                           "n_tasks": 1, "n_messages": 0, "converged": True})
    z = np.zeros((4, 4), np.uint8)
    return TrialLog(config=MissionConfig(predictor="prior"), series=series,
                    trajectory_m=np.zeros((len(times), 1, 2), np.float32), trajectory_time_s=times,
                    truth=z, team_map=z, entropy=z.astype(np.float32), snapshots={}, frames=None,
                    meta={"town": {"seed": [0, trial]}})


def test_never_reached_trials_count_as_later_than_all():
    t = np.array([10.0, 20.0, np.nan])
    assert figs._censored_quantile(t, 0.5) == 20.0  # not the median of the two that reached (15)
    assert figs._censored_quantile(t, 0.75) == math.inf
    assert figs._censored_quantile(np.array([np.nan, np.nan, 5.0]), 0.5) == math.inf


def test_team_size_rows_table_and_figure(tmp_path):
    logs = {1: {"visible": [_log(0, 50.0), _log(1, 70.0), _log(2, np.nan)]},
            3: {"visible": [_log(0, 20.0), _log(1, 25.0), _log(2, 30.0)]}}
    rows = figs.team_size_rows(logs)
    pick = {r["robots"]: r for r in rows if r["quantity"] == figs.OBSERVED[1] and r["threshold_pct"] == 90}
    assert pick[1]["median_s"] == 70.0 and pick[1]["reached"] == 2 and pick[1]["q75_s"] == math.inf
    assert pick[3]["median_s"] == 25.0 and (pick[3]["q25_s"], pick[3]["q75_s"]) == (20.0, 30.0)
    csv, md = figs.team_size_table(logs, tmp_path / "t.csv", tmp_path / "t.md")
    frame = pd.read_csv(csv)
    assert list(frame.columns) == list(figs.TEAM_SIZE_COLUMNS) and set(frame["robots"]) == {1, 3}
    text = md.read_text()
    assert "| 1 | visible | 90 % | 2/3 | 70.0 | 50.0 - not reached |" in text
    path = figs.team_size_figure(logs, tmp_path / "t.png")
    assert path.is_file() and path.stat().st_size > 1000


def test_explore_and_experiment_share_the_team_size_limit():
    from genexplore.cli.explore_cmd import MAX_ROBOTS as EXPLORE_MAX
    from genexplore.experiment.run import MAX_ROBOTS

    assert EXPLORE_MAX == MAX_ROBOTS == 30
