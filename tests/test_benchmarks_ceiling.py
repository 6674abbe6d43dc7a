"""The explorable ceiling (benchmarks/explorable_ceiling.py) counts what a team can ever see."""

from __future__ import annotations

import numpy as np

from tests.helpers.benchmarks import load_benchmark


def _module():
    return load_benchmark("explorable_ceiling")


def test_a_room_behind_a_narrow_door_lowers_the_ceiling(tmp_path):
    from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid
    from genexplore.world.mapio import save_map

    cells = np.full((60, 120), FREE, dtype=np.uint8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = OCCUPIED
    cells[:, 60] = OCCUPIED  # a wall across the map
    open_path = tmp_path / "open.npz"
    save_map(open_path, OccupancyGrid(cells.copy(), 0.1))
    cells[28:32, 60] = FREE  # a 0.4 m door: too narrow for a 0.5 m robot, wide for a 0.1 m one
    door_path = tmp_path / "door.npz"
    save_map(door_path, OccupancyGrid(cells, 0.1))
    mod = _module()
    walled = mod.ceiling(str(open_path), 0.5, 0.5)
    assert 0.45 < walled["ceiling"] < 0.55  # one half of two rooms; the wall seen from one side only
    wide = mod.ceiling(str(door_path), 0.1, 0.5)
    narrow = mod.ceiling(str(door_path), 0.5, 0.5)
    # through the door the lidar sees into the far room even when the robot cannot pass it
    assert wide["ceiling"] > 0.95 and walled["ceiling"] < narrow["ceiling"] <= wide["ceiling"]
    assert narrow["reachable_free"] < 0.5 < wide["reachable_free"]
