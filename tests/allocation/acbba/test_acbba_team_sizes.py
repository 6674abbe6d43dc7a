"""Every team size the mission accepts (1-30) runs to the end on a small and a crowded map.

Teams of 20-30 robots in a walled 20 m room used to crash inside ACBBA (``IndexError`` in
``Agent.message``): with that many robots an allocation hits the mission's message limit, the
cut-short run leaves broadcasts pending, and the done tasks removed before the next run
renumbered the task columns those broadcasts named.  A short time cap keeps this fast; the
crash came within the first allocations.
"""

import numpy as np
import pytest

from genexplore.mission.config import MissionConfig
from genexplore.mission.trial import run_trial
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid

MAX_ROBOTS = 30


def walled_room(n_cells: int, *, pillars: bool = False) -> OccupancyGrid:
    cells = np.full((n_cells, n_cells), FREE, dtype=np.uint8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCCUPIED
    if pillars:  # a crowded floor: a pillar every 4 cells
        cells[4:-4:4, 4:-4:4] = OCCUPIED
    return OccupancyGrid(cells, 0.5)


@pytest.mark.parametrize("room", [walled_room(40), walled_room(24, pillars=True)], ids=["room20m", "crowded12m"])
def test_every_team_size_explores_without_error(room):
    for n_robots in range(1, MAX_ROBOTS + 1):
        cfg = MissionConfig(n_robots=n_robots, predictor="prior", reward="constant", start="region",
                            start_spacing_m=1.0, time_cap_s=5.0)
        log = run_trial(room, cfg, np.random.default_rng(0))
        assert len(log.series) > 0
        assert log.trajectory_m.shape[1:] == (n_robots, 2)
