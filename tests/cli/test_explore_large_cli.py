"""``genexplore explore`` on the largest map it is meant to handle: 2,000 x 2,000 cells at 0.1 m
(a 200 m x 200 m floor)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from genexplore.cli import main
from genexplore.world.grid import OccupancyGrid
from genexplore.world.mapio import save_map


@pytest.mark.slow  # a 4-million-cell map: ~20-60 s for 2 simulated seconds
def test_explore_runs_on_a_2000_by_2000_map_at_0_1_m(tmp_path, capsys):
    from PIL import Image

    from genexplore.experiment.figures import MAX_FRAME_PIXELS
    from genexplore.world.town import TownConfig, town_from_seed

    town = town_from_seed((5, 0), TownConfig(size_m=(200.0, 200.0)))  # 400 x 400 cells of 0.5 m
    cells = np.repeat(np.repeat(town.grid.cells, 5, axis=0), 5, axis=1)
    path = save_map(tmp_path / "big.npz", OccupancyGrid(cells, 0.1, (0.0, 0.0)))
    out = tmp_path / "run"
    code = main(["explore", "--map", str(path), "--out", str(out), "--predictor", "prior",
                 "--time-cap-s", "2", "--robots", "3", "--no-progress"])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert "2000 x 2000 cells of 0.1 m" in stdout
    payload = json.loads((out / "trial" / "log.json").read_text())
    assert payload["meta"]["resolution_m"] == 0.1 and payload["config"]["lidar"]["n_rays"] >= 629
    series = __import__("pandas").read_parquet(out / "trial" / "series.parquet")
    assert series["explored"].iloc[-1] > 0.0
    with Image.open(out / "animation.gif") as gif:
        assert max(gif.size) <= MAX_FRAME_PIXELS
