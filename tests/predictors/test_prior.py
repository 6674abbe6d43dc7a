"""The prior predictor: unknown cells free, observed cells restored, no weights."""

import numpy as np
import pytest

from genexplore.predictors import load_predictor, make_predictor
from genexplore.predictors.prior import PriorConfig, PriorPredictor
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


def test_unknown_cells_are_free_and_observed_restored():
    rng = np.random.default_rng(0)
    cells = rng.integers(0, 3, size=(50, 70)).astype(np.uint8)
    pred = PriorPredictor(PriorConfig(resolution=64)).predict(cells, n_samples=3)
    assert pred.shape == (3, 50, 70) and pred.dtype == np.float32
    assert np.all(pred[:, cells == UNKNOWN] == 0.0)
    assert np.all(pred[:, cells == OCCUPIED] == 1.0)
    assert np.all(pred[:, cells == FREE] == 0.0)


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


def test_save_load_round_trip(tmp_path):
    p = make_predictor("prior", resolution=64)
    p.save_pretrained(tmp_path / "prior")
    q = load_predictor(tmp_path / "prior")
    assert isinstance(q, PriorPredictor) and q.config == p.config
