import numpy as np
import pytest

from genexplore.world.grid import CellState, OccupancyGrid, coverage, observable_mask


def test_world_cell_round_trip_and_origin_convention():
    grid = OccupancyGrid.full((4, 6), CellState.FREE, resolution_m=0.5, origin_m=(10.0, -2.0))
    # cell [0, 0] is the lower-left one: its centre is half a cell from the origin corner
    x, y = grid.cell_to_world(0, 0)
    assert (x, y) == (10.25, -1.75)
    # rows grow with y, columns with x
    row, col = grid.world_to_cell(10.0 + 5 * 0.5 + 0.1, -2.0 + 3 * 0.5 + 0.1)
    assert (int(row), int(col)) == (3, 5)
    rows, cols = np.meshgrid(np.arange(4), np.arange(6), indexing="ij")
    back = grid.world_to_cell(*grid.cell_to_world(rows, cols))
    assert np.array_equal(back[0], rows) and np.array_equal(back[1], cols)
    assert grid.size_m == (3.0, 2.0)
    assert not grid.in_bounds(4, 0) and grid.in_bounds(3, 5)


@pytest.mark.parametrize(
    "cells, match",
    [
        (np.zeros((3, 3), dtype=np.int32), "dtype uint8"),
        (np.zeros((3,), dtype=np.uint8), "2-D"),
        (np.full((3, 3), 7, dtype=np.uint8), "value 7"),
        (np.zeros((0, 3), dtype=np.uint8), "empty"),
    ],
)
def test_bad_cells_are_refused(cells, match):
    with pytest.raises(ValueError, match=match):
        OccupancyGrid(cells)


def test_bad_resolution_refused():
    with pytest.raises(ValueError, match="resolution_m"):
        OccupancyGrid(np.zeros((2, 2), dtype=np.uint8), resolution_m=0)


def test_observable_mask_excludes_building_interiors():
    cells = np.full((7, 7), CellState.FREE, dtype=np.uint8)
    cells[1:6, 1:6] = CellState.OCCUPIED  # a 5x5 building
    obs = observable_mask(cells)
    assert obs[0, 0] and obs[1, 1] and obs[1, 3]  # free and wall cells
    assert not obs[3, 3] and not obs[2, 2]  # interior cells never seen
    assert obs.sum() == 49 - 9
    observed = np.zeros_like(cells)
    observed[0, :] = CellState.FREE
    assert coverage(observed, obs) == pytest.approx(7 / 40)


def test_grid_larger_than_max_cells_refused():
    from genexplore.world.grid import MAX_CELLS

    assert MAX_CELLS == 25_000_000
    OccupancyGrid(np.zeros((5000, 5000), np.uint8))  # exactly the limit is fine
    with pytest.raises(ValueError, match=r"cells of 5001 x 5000 = 25005000 cells is more than "
                                         r"the limit of 25000000 cells \(genexplore.world.grid.MAX_CELLS\)"):
        OccupancyGrid(np.zeros((5001, 5000), np.uint8))
