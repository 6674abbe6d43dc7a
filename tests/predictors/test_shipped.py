"""The checkpoints shipped in the package load offline and predict as their families should."""

import dataclasses

import numpy as np
import pytest

from genexplore.predictors.registry import DEFAULT_PREDICTOR, load_predictor, shipped_checkpoint
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN

SHIPPED = ("lama", "lama-indoor", "ldm", "repaint")


def _observed() -> np.ndarray:
    cells = np.full((60, 60), UNKNOWN, np.uint8)
    cells[:, :30] = FREE
    cells[10:20, 5:15] = OCCUPIED
    return cells


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_checkpoint_loads_and_predicts(name):
    folder = shipped_checkpoint(name)
    assert folder is not None and (folder / "model.safetensors").is_file()
    assert (folder / "MODEL_CARD.md").is_file()
    pred = load_predictor(name)
    from genexplore.predictors.registry import SHIPPED_VARIANTS

    assert pred.name == SHIPPED_VARIANTS.get(name, name)  # a variant is a checkpoint of its family
    if name == "repaint":  # as configured one call is 910 UNet evaluations: a short chain here
        pred.config = dataclasses.replace(pred.config, num_inference_steps=4, jump_length=1,
                                          jump_n_sample=1)
    obs = _observed()
    k = 2 if pred.stochastic else 1
    out = pred.predict(obs, n_samples=k, generator=0)
    assert out.shape == (k, 60, 60) and out.dtype == np.float32
    assert np.all((out >= 0) & (out <= 1))
    assert np.all(out[:, obs == OCCUPIED] == 1.0) and np.all(out[:, obs == FREE] == 0.0)
    if pred.stochastic:  # independent samples differ where the map is unknown
        assert not np.array_equal(out[0], out[1])


def test_default_is_a_shipped_checkpoint():
    assert DEFAULT_PREDICTOR in SHIPPED
    assert load_predictor("default").name == DEFAULT_PREDICTOR


def test_the_indoor_checkpoint_differs_from_the_towns_one_and_predicts_walls_indoors():
    towns, indoor = load_predictor("lama"), load_predictor("lama-indoor")
    cells = np.full((200, 200), UNKNOWN, np.uint8)  # a corridor seen, rooms beside it unknown
    cells[95:105, 20:180] = FREE
    cells[94, 20:180] = cells[105, 20:180] = OCCUPIED
    a, b = towns.predict(cells)[0], indoor.predict(cells)[0]
    assert not np.allclose(a, b)
    assert np.isfinite(b).all() and (b[cells == UNKNOWN] > 0.0).any()
