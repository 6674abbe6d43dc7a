"""The checkpoints shipped in the package load offline and predict as their families should."""

import dataclasses

import numpy as np
import pytest

from genexplore.predictors.registry import DEFAULT_PREDICTOR, load_predictor, shipped_checkpoint
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN

SHIPPED = ("lama", "ldm", "repaint")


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
    assert pred.name == name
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
