"""Hand-built trial logs for the experiment's table, figure and statistics tests: the times a
log reaches each threshold are chosen, not simulated."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from genexplore.mission import MissionConfig, TrialLog


def _log(trial: int, times: np.ndarray, explored: np.ndarray, accuracy: np.ndarray) -> TrialLog:
    series = pd.DataFrame({"time_s": times, "explored": explored, "pred_acc_observable": accuracy,
                           "pred_acc_all": accuracy, "obs_acc_observable": accuracy, "obs_acc_all": accuracy,
                           "n_tasks": 1, "n_messages": 0, "converged": True})
    z = np.zeros((4, 4), np.uint8)
    return TrialLog(config=MissionConfig(predictor="prior"), series=series,
                    trajectory_m=np.zeros((len(times), 1, 2), np.float32), trajectory_time_s=times,
                    truth=z, team_map=z, entropy=z.astype(np.float32), snapshots={}, frames=None,
                    meta={"town": {"seed": [0, trial]}})


def accuracy_log(trial: int, t99_8: float, *, slope: float = 1.0) -> TrialLog:
    """A log of trial ``trial`` whose predicted-map accuracy reaches 99.8 % at ``t99_8`` s (never
    if NaN) and whose explored fraction grows linearly with ``slope`` % per second (capped
    below 100 %)."""
    times = np.arange(0.0, 301.0, 1.25)
    acc = np.where(times >= (t99_8 if math.isfinite(t99_8) else np.inf), 0.999, 0.97)
    explored = np.minimum(0.01 * slope * times, 0.995)
    return _log(trial, times, explored, acc)


def explored_log(trial: int, t_explored_90: float) -> TrialLog:
    """A log of trial ``trial`` whose explored fraction (and accuracy) jumps from 50 % to 95 % at
    ``t_explored_90`` s (never if NaN)."""
    times = np.arange(0.0, 101.0, 2.5)
    reached = times >= (t_explored_90 if math.isfinite(t_explored_90) else np.inf)
    explored = np.where(reached, 0.95, 0.5)
    return _log(trial, times, explored, explored)
