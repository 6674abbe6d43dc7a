"""A property of every reward setting: the team never stays stalled.

On generated floor plans and towns (:func:`benchmarks.stall_sweep.worlds`: a 20-25 m x 15-20 m
plan at 0.1 m, a 40 m town at 0.5 m) with 1, 3 and 5 robots, whenever the stall detector sees
the team stalled (no new area and no task reached for one window while a frontier remains), the
stall ends within one more window (one still open when the trial ends has lasted at most
that long), and the team explores on.  The ``generative`` setting runs with its life cycle
(goals held far longer than their travel time are retired) and its goal hysteresis on, the
paper's settings with both off.  With the ``prior`` predictor used here the signal is flat,
so these small worlds do not need the stall reaction; that the reaction moves an idle team is
tested in ``test_uncertainty_wiring.py``.

Size: the fast test is 2 worlds x 1 seed x 3 team sizes of ``generative`` (6 trials, 40 s
each); the slow one 2 worlds x 4 seeds x 3 team sizes x 4 settings (``generative``,
``generative-paper``, ``visible``, ``constant``: 96 trials, 60 s each).
``benchmarks/stall_sweep.py`` runs the longer sweep (the field's baselines included, which do
not react and can stay stalled).
"""

from __future__ import annotations

import pytest

from benchmarks.stall_sweep import trial, worlds

WINDOW_S = 10.0


def _check(log, kind: str, setting: str) -> None:
    explored = log.series["explored"].to_numpy()
    assert explored[-1] > explored[0] + 0.2, (kind, setting, explored[-1])
    for start, end in log.meta["stalls_s"]:  # a stall still open at the end counts up to the end
        assert end - start <= 2 * WINDOW_S, (kind, setting, log.meta["stalls_s"])
    assert ("tasks_retired" in log.meta) == (setting == "generative")


@pytest.mark.parametrize("n_robots", [1, 3, 5])
def test_the_generative_team_never_stays_stalled(n_robots):
    for kind, world in worlds(0):
        _check(trial(world, "generative", n_robots, 0, 40.0, WINDOW_S), kind, "generative")


@pytest.mark.slow
@pytest.mark.parametrize("setting", ["generative", "generative-paper", "visible", "constant"])
@pytest.mark.parametrize("n_robots", [1, 3, 5])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_no_setting_stays_stalled(seed, n_robots, setting):
    for kind, world in worlds(seed):
        _check(trial(world, setting, n_robots, seed, 60.0, WINDOW_S), kind, setting)
