"""Test-time augmentation: the 8 symmetries in one batch, outputs turned back, observed kept."""

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.predictors.augment import (
    AugmentedPredictor,
    dihedral_inverse,
    predict_augmented,
    predict_augmented_many,
)
from genexplore.predictors.base import MapPredictor
from genexplore.predictors.data import dihedral
from genexplore.predictors.prior import PriorConfig
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN


class RampPredictor(MapPredictor):
    """Not equivariant: predicts the column index / S on every pixel (counts its calls)."""

    name = "prior"  # any registered family name; never saved
    config_class = PriorConfig
    requires_checkpoint = False

    def __init__(self, config):
        super().__init__(config)
        self.batches = []

    def _inpaint(self, images, masks, n_samples, generator):
        self.batches.append(images.shape[0])
        b, s, _ = images.shape
        ramp = np.broadcast_to(np.arange(s, dtype=np.float32) / s, (b, n_samples, s, s))
        return np.ascontiguousarray(ramp)


def _asymmetric_map(n=16):
    cells = np.full((n, n), UNKNOWN, np.uint8)
    cells[:3, :] = FREE
    cells[1, 2:7] = OCCUPIED
    cells[5:8, 10] = FREE
    return cells


def test_inverse_undoes_each_transform():
    a = np.arange(12.0).reshape(3, 4)
    for k in range(8):
        assert np.array_equal(dihedral_inverse(dihedral(a, k), k), a)
    assert len({dihedral(np.arange(9).reshape(3, 3), k).tobytes() for k in range(8)}) == 8


def test_one_batch_outputs_turned_back_and_observed_restored():
    p = RampPredictor(PriorConfig(resolution=16))
    cells = _asymmetric_map()
    out = predict_augmented(p, cells)
    assert out.shape == (8, 16, 16) and out.dtype == np.float32
    assert p.batches == [8]  # the 8 transformed maps went through one call
    known = cells != UNKNOWN
    for k in range(8):
        assert np.array_equal(out[k][known], (cells[known] == OCCUPIED).astype(np.float32))
        # output k is the ramp predicted in frame k, turned back into the map's frame
        plain = p.predict(dihedral(cells, k))[0]
        assert np.array_equal(out[k], dihedral_inverse(plain, k))
    # the ramp is not equivariant, so the 8 views disagree on unknown cells
    assert np.ptp(out[:, ~known], axis=0).max() > 0.5
    assert np.array_equal(out[0], p.predict(cells)[0])


def test_tiny_lama_symmetric_input_gives_turned_copies_and_batch_matches_single(tiny_lama):
    n = 32
    sym = np.full((n, n), UNKNOWN, np.uint8)
    sym[12:20, 12:20] = FREE
    sym[15:17, 15:17] = OCCUPIED  # invariant under all 8 symmetries
    out = predict_augmented(tiny_lama, sym)
    y = tiny_lama.predict(sym)[0]  # every transformed input equals sym, so each view is y
    for k in range(8):
        assert np.allclose(out[k], dihedral_inverse(y, k), atol=1e-5)
    cells = _asymmetric_map(n)
    many = predict_augmented_many(tiny_lama, [cells, sym])
    assert many.shape == (2, 8, n, n)
    for k in range(8):
        single = dihedral_inverse(tiny_lama.predict(dihedral(cells, k))[0], k)
        assert np.allclose(many[0, k], single, atol=1e-5)
    known = cells != UNKNOWN
    assert np.array_equal(many[0][:, known], np.broadcast_to(cells[known] == OCCUPIED, (8, known.sum())))


def test_wrapper_and_input_checks(tiny_lama):
    aug = AugmentedPredictor(tiny_lama)
    cells = _asymmetric_map(32)
    assert aug.predict(cells).shape == (8, 32, 32)
    assert aug.predict(cells, n_samples=2).shape == (2, 32, 32)
    assert aug.name == "lama+tta" and aug.resolution == 32
    with pytest.raises(InputError, match="square"):
        aug.predict(np.zeros((32, 30), np.uint8))
    with pytest.raises(InputError, match="n_transforms"):
        aug.predict(cells, n_samples=9)
    with pytest.raises(InputError):
        predict_augmented_many(tiny_lama, [])
