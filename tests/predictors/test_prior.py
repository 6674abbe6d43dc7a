"""The prior predictor: unknown cells free, no weights (the interface itself, observed cells
restored and the save/load round trip included, is the conformance check's, in test_checker.py)."""

import numpy as np
import pytest

from genexplore.predictors import load_predictor
from genexplore.predictors.prior import PriorConfig, PriorPredictor
from genexplore.world.grid import UNKNOWN, OccupancyGrid


def test_unknown_cells_are_free():
    rng = np.random.default_rng(0)
    cells = rng.integers(0, 3, size=(50, 70)).astype(np.uint8)
    pred = PriorPredictor(PriorConfig(resolution=64)).predict(cells, n_samples=3)
    assert np.all(pred[:, cells == UNKNOWN] == 0.0)


def test_prior_needs_no_checkpoint_and_loads_by_name():
    assert PriorPredictor.requires_checkpoint is False
    p = load_predictor("prior")
    assert isinstance(p, PriorPredictor)
    grid = OccupancyGrid.full((20, 20))
    assert np.all(p.predict(grid) == 0.0)  # all-unknown: still a prediction


@pytest.mark.parametrize("bad", [dict(resolution=100), dict(resolution=0), dict(max_scale=0.5),
                                 dict(resolution=64.0)])
def test_config_validation_names_field(bad):
    field = next(iter(bad))
    with pytest.raises(ValueError, match=field):
        PriorConfig(**bad)

