"""A property of the generative setting: the team never stays stalled.

On generated floor plans and towns, with 1, 3 and 5 robots, whenever the stall detector sees the
team stalled (no new area and no task reached for one window while a frontier remains), the
stall ends within two more windows, and the team explores on.  With the ``prior`` predictor used
here the signal is flat, so these small worlds do not need the stall reaction (the same holds
with it off); that the reaction moves an idle team is tested in
``test_uncertainty_wiring.py``.  ``benchmarks/stall_sweep.py`` runs the longer sweep over every
setting (the field's baselines included, which do not react and can stay stalled).
"""

from __future__ import annotations

import pytest

from benchmarks.stall_sweep import trial, worlds

WINDOW_S = 10.0


@pytest.mark.slow
@pytest.mark.parametrize("n_robots", [1, 3, 5])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_generative_team_never_stays_stalled(seed, n_robots):
    for kind, world in worlds(seed):
        log = trial(world, "generative", n_robots, seed, 60.0, WINDOW_S)
        explored = log.series["explored"].to_numpy()
        assert explored[-1] > explored[0] + 0.3, (kind, explored[-1])
        for start, end in log.meta["stalls_s"]:
            assert end - start <= 3 * WINDOW_S, (kind, log.meta["stalls_s"])
