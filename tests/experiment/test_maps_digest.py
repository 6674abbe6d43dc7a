"""The map digest an experiment stores: it changes when only the cell size or only the origin
of a map changes (the same cells, another world), so a resume after such an edit is refused;
it does not change when the same grid is stored in another file format."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.experiment.config import ExperimentConfig
from genexplore.experiment.maps import check_maps, grid_digest, load_maps
from genexplore.mission import MissionConfig
from genexplore.world.grid import FREE, OCCUPIED, OccupancyGrid
from genexplore.world.mapio import save_map


def _cells(h: int = 30, w: int = 40) -> np.ndarray:
    cells = np.full((h, w), FREE, dtype=np.uint8)
    cells[10:12, 5:20] = OCCUPIED  # a wall inside; the edge stays free for the starts
    cells[18:25, 25:32] = OCCUPIED
    return cells


def _grid(res: float = 0.5, origin: tuple[float, float] = (0.0, 0.0), cells=None) -> OccupancyGrid:
    return OccupancyGrid(_cells() if cells is None else cells, res, origin)


@pytest.mark.parametrize("other", [
    {"res": 0.25}, {"res": 0.5000001}, {"res": 1.0},
    {"origin": (1.0, 0.0)}, {"origin": (0.0, 1.0)}, {"origin": (0.0, -0.5)}, {"origin": (1e-9, 0.0)},
], ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()))
def test_resolution_or_origin_alone_changes_the_digest(other):
    base = grid_digest(_grid())
    assert grid_digest(_grid()) == base  # the same grid, the same digest
    assert grid_digest(_grid(**other)) != base


def test_swapped_origin_and_reshaped_cells_change_the_digest():
    assert grid_digest(_grid(origin=(2.0, 3.0))) != grid_digest(_grid(origin=(3.0, 2.0)))
    cells = _cells()
    # the same bytes in another shape
    assert grid_digest(_grid(cells=cells.reshape(40, 30))) != grid_digest(_grid(cells=cells))
    changed = cells.copy()
    changed[5, 5] = OCCUPIED
    assert grid_digest(_grid(cells=changed)) != grid_digest(_grid(cells=cells))


def test_the_digest_is_the_grids_not_the_files(tmp_path):
    grid = _grid(res=0.25, origin=(-3.5, 12.0))
    npz = save_map(tmp_path / "m.npz", grid)
    yaml = save_map(tmp_path / "m.yaml", grid)
    a, b = load_maps([npz, yaml])
    assert grid_digest(a) == grid_digest(b) == grid_digest(grid)


@pytest.mark.parametrize("edit", [{"res": 0.25}, {"origin": (0.0, 7.5)}], ids=["resolution", "origin"])
@pytest.mark.parametrize("suffix", [".npz", ".yaml"])
def test_a_map_whose_resolution_or_origin_was_edited_is_refused(tmp_path, edit, suffix):
    path = save_map(tmp_path / f"floor{suffix}", _grid())
    config = ExperimentConfig(rewards=("visible",), trials=1, mission=MissionConfig(predictor="prior"),
                              maps=(str(path),), map_digests=(grid_digest(load_maps([path])[0]),))
    check_maps(config)  # as stored: accepted
    save_map(path, _grid(**edit))  # the same cells, another cell size or origin
    with pytest.raises(InputError, match=f"map {path} changed since this experiment started"):
        check_maps(config)
