"""The prior predictor: unknown cells free, no weights (the interface itself, observed cells
restored and the save/load round trip included, is the conformance check's, in test_checker.py)."""

import numpy as np
import pytest

from genexplore.predictors import load_predictor
from genexplore.predictors.prior import PriorConfig, PriorPredictor
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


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



# -- the fast path: bit-identical to the encode / inpaint / decode round trip ----------------
def _random_map(rng, shape):
    """Cells of one of several kinds: uniform states, all unknown, all known, or blocks of
    known space (walls and open ground) in an unknown map."""
    kind = int(rng.integers(4))
    if kind == 0:
        return rng.integers(0, 3, size=shape).astype(np.uint8)
    if kind == 1:
        return np.full(shape, UNKNOWN, np.uint8)
    if kind == 2:
        return rng.choice(np.array([FREE, OCCUPIED], np.uint8), size=shape, p=[0.8, 0.2])
    cells = np.full(shape, UNKNOWN, np.uint8)
    for _ in range(int(rng.integers(1, 6))):
        r0, c0 = int(rng.integers(shape[0])), int(rng.integers(shape[1]))
        r1, c1 = r0 + int(rng.integers(1, shape[0] + 1)), c0 + int(rng.integers(1, shape[1] + 1))
        cells[r0:r1, c0:c1] = rng.choice(np.array([FREE, OCCUPIED], np.uint8))
    return cells


def _shapes(rng, resolution, limit):
    """Odd, thin, square, below / at / above the resolution, and at the size limit."""
    fixed = [(1, 1), (1, limit), (limit, 1), (limit, limit), (limit, limit - 1),
             (resolution, resolution), (resolution + 1, resolution - 1), (7, 13), (3, 1)]
    fixed = [(min(h, limit), min(w, limit)) for h, w in fixed]
    drawn = [tuple(int(v) for v in rng.integers(1, limit + 1, size=2)) for _ in range(20)]
    return fixed + drawn


def _bits(a):
    return np.ascontiguousarray(a).view(np.uint32)  # +0.0 and -0.0 differ here


@pytest.mark.parametrize("resolution,max_scale", [(8, 1.0), (16, 2.0), (64, 1.5), (128, 2.0)])
def test_fast_path_is_bit_identical_to_the_resampled_path(resolution, max_scale):
    rng = np.random.default_rng(resolution)
    p = PriorPredictor(PriorConfig(resolution=resolution, max_scale=max_scale))
    limit = int(max_scale * resolution)
    for shape in _shapes(rng, resolution, limit):
        batch = [_random_map(rng, shape) for _ in range(int(rng.integers(1, 4)))]
        n = int(rng.integers(1, 4))
        fast = p.predict_many(batch, n_samples=n, generator=int(rng.integers(100)))
        slow = p._predict_many_resampled(batch, n_samples=n, generator=0)
        assert fast.shape == slow.shape == (len(batch), n, *shape)
        assert fast.dtype == slow.dtype == np.float32
        assert np.array_equal(_bits(fast), _bits(slow)), shape
        assert np.array_equal(_bits(p.predict(batch[0], n_samples=n)), _bits(slow[0]))
        assert np.array_equal(_bits(p.predict_many(np.stack(batch), n_samples=n)), _bits(slow))
        grid = OccupancyGrid(batch[0], 0.5)
        assert np.array_equal(_bits(p.predict(grid, n_samples=n)), _bits(slow[0]))
        # the arrays are fresh: writing to one does not change another call's
        fast[...] = 0.5
        assert np.array_equal(_bits(p.predict_many(batch, n_samples=n)), _bits(slow))


def test_fast_path_leaves_its_input_alone():
    cells = np.random.default_rng(1).integers(0, 3, size=(40, 30)).astype(np.uint8)
    frozen = cells.copy()
    out = PriorPredictor(PriorConfig(resolution=32)).predict(cells, n_samples=2)
    out[...] = 1.0
    assert np.array_equal(cells, frozen)


@pytest.mark.parametrize("call", [
    lambda p: p([np.full((257, 8), UNKNOWN, np.uint8)]),                       # above the limit
    lambda p: p([np.zeros((8, 8), np.uint8), np.zeros((8, 9), np.uint8)]),     # mixed shapes
    lambda p: p([]),                                                           # empty batch
    lambda p: p([np.zeros((8, 8), np.float64)]),                               # wrong dtype
    lambda p: p([np.full((8, 8), np.nan)]),                                    # NaN
    lambda p: p([np.full((8, 8), 3, np.uint8)]),                               # bad state
    lambda p: p([np.zeros(8, np.uint8)]),                                      # 1-D
    lambda p: p([np.zeros((8, 8), np.uint8)], n_samples=0),                    # n_samples
    lambda p: p([np.zeros((8, 8), np.uint8)], n_samples=1.5),
    lambda p: p([np.zeros((8, 8), np.uint8)], generator="seed"),               # generator
])
def test_fast_path_refuses_what_the_resampled_path_refuses(call):
    p = PriorPredictor(PriorConfig())
    messages = []
    for predict in (p.predict_many, p._predict_many_resampled):
        with pytest.raises(ValueError) as info:
            call(predict)
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_a_subclass_with_its_own_inpainting_still_gets_it():
    class Half(PriorPredictor):
        name = "half-prior-test"

        def _inpaint(self, images, masks, n_samples, generator):
            return np.full((len(images), n_samples, *images.shape[1:]), 0.5, np.float32)

    cells = np.full((20, 12), UNKNOWN, np.uint8)
    cells[0, 0] = OCCUPIED
    out = Half(PriorConfig(resolution=16)).predict(cells, n_samples=2)
    assert out[0, 0, 0] == 1.0 and np.all(out[:, 10, 6] == 0.5)
