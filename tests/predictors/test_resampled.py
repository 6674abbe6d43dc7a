"""ResampledPredictor: a 0.5 m-trained predictor on 0.1 m maps and on maps larger than its input."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.predictors.resampled import ResampledPredictor, downsample_cells, tile_starts
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


class Recording:
    """A stand-in predictor: probability 0.3 everywhere, remembering the batches it was given."""

    name = "recording"

    class config:  # noqa: N801 - mimics a predictor config
        max_scale = 2.0

    resolution = 128

    def __init__(self):
        self.calls = []

    def predict_many(self, observed, *, n_samples=1, generator=None):
        self.calls.append([np.asarray(o).copy() for o in observed])
        b, (h, w) = len(observed), np.asarray(observed[0]).shape
        return np.full((b, n_samples, h, w), 0.3, dtype=np.float32)


def test_downsample_keeps_thin_walls_and_needs_half_known():
    cells = np.full((10, 10), FREE, dtype=np.uint8)
    cells[:, 7] = OCCUPIED  # a wall one fine cell thick
    cells[:5, :3] = UNKNOWN  # 15 of the top-left block's 25 cells unknown
    coarse = downsample_cells(cells, 5)
    assert coarse.shape == (2, 2)
    assert coarse[0, 0] == UNKNOWN and coarse[1, 0] == FREE
    assert coarse[0, 1] == OCCUPIED and coarse[1, 1] == OCCUPIED
    assert downsample_cells(cells, 1) is cells
    # a partial last block: cells beyond the edge count as unknown
    assert downsample_cells(np.full((6, 6), FREE, np.uint8), 5)[1, 1] == UNKNOWN


def test_tile_starts_cover_the_map_with_full_tiles():
    assert tile_starts(150, 200) == [0]
    starts = tile_starts(450, 200)
    assert starts[0] == 0 and starts[-1] == 250 and all(b - a <= 100 for a, b in zip(starts, starts[1:]))


def test_fine_large_map_is_tiled_at_training_resolution_and_observed_cells_restored():
    rng = np.random.default_rng(0)
    cells = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.uint8), size=(300, 1300), p=[0.6, 0.3, 0.1])
    inner = Recording()
    model = ResampledPredictor(inner, 0.1)
    assert model.factor == 5 and not model.passthrough(cells.shape)
    out = model.predict(OccupancyGrid(cells, 0.1), n_samples=2)
    assert out.shape == (2, 300, 1300) and out.dtype == np.float32
    assert len(inner.calls) == 1  # every tile in one batch
    tiles = inner.calls[0]
    assert {t.shape for t in tiles} == {(200, 200)}  # 0.5 m tiles of the training town's side
    assert len(tiles) == 2  # coarse 60 x 260, padded to 200 rows: tiles at columns 0 and 60
    assert (tiles[0][60:] == FREE).all()  # the padding is known free
    assert (out[:, cells == OCCUPIED] == 1.0).all() and (out[:, cells == FREE] == 0.0).all()
    assert np.allclose(out[:, cells == UNKNOWN], 0.3)
    unpadded = Recording()
    ResampledPredictor(unpadded, 0.1, pad_small=False).predict(cells)
    assert {t.shape for t in unpadded.calls[0]} == {(60, 200)}


def test_small_fine_map_is_padded_to_a_tile_with_known_free_and_cropped_back():
    cells = np.full((400, 300), UNKNOWN, dtype=np.uint8)  # 80 x 60 coarse cells
    cells[:200, :150] = FREE
    cells[100, :150] = OCCUPIED
    inner = Recording()
    out = ResampledPredictor(inner, 0.1).predict(cells)
    (tile,) = inner.calls[0]
    assert tile.shape == (200, 200)
    assert (tile[80:] == FREE).all() and (tile[:, 60:] == FREE).all()
    assert (tile[:40, :30] != UNKNOWN).all() and (tile[40:80, 30:60] == UNKNOWN).all()
    assert out.shape == (1, 400, 300)
    assert np.allclose(out[0, cells == UNKNOWN], 0.3) and (out[0, cells == OCCUPIED] == 1.0).all()
    with pytest.raises(InputError, match="pad_small"):
        ResampledPredictor(inner, 0.1, pad_small="yes")


def test_map_at_training_resolution_goes_through_unchanged():
    from genexplore.predictors import load_predictor

    prior = load_predictor("prior")
    cells = np.full((60, 90), UNKNOWN, dtype=np.uint8)
    cells[20:40, 20:50] = FREE
    cells[20, 20:50] = OCCUPIED
    model = ResampledPredictor(prior, 0.5)
    assert model.passthrough(cells.shape)
    np.testing.assert_array_equal(model.predict(cells), prior.predict(cells))


def test_refuses_a_non_predictor():
    with pytest.raises(InputError, match="map predictor"):
        ResampledPredictor(object(), 0.1)


def test_overlapping_tiles_blend_without_a_step():
    """Tiles that disagree (each predicts its own constant) meet smoothly: no jump bigger than
    a small part of the disagreement between neighbouring columns."""

    class PerTile(Recording):
        def predict_many(self, observed, *, n_samples=1, generator=None):
            b, (h, w) = len(observed), np.asarray(observed[0]).shape
            values = np.linspace(0.1, 0.9, b, dtype=np.float32)
            return np.broadcast_to(values[:, None, None, None], (b, n_samples, h, w)).copy()

    model = ResampledPredictor(PerTile(), 0.5, tile_cells=40)
    out = model.predict(np.zeros((40, 300), np.uint8))[0]  # wider than the model takes: tiled
    row = out[20]
    assert row[0] == pytest.approx(0.1, abs=0.02) and row[-1] == pytest.approx(0.9, abs=0.02)
    assert np.abs(np.diff(row)).max() < 0.1


class Quadrants(Recording):
    """Probability by position: 0.9 in the left half of what it is given, 0.1 in the right."""

    def predict_many(self, observed, *, n_samples=1, generator=None):
        self.calls.append([np.asarray(o).copy() for o in observed])
        b, (h, w) = len(observed), np.asarray(observed[0]).shape
        out = np.full((b, n_samples, h, w), 0.1, dtype=np.float32)
        out[..., : w // 2] = 0.9
        return out


def test_downscale_predicts_the_whole_map_in_one_piece_within_the_limit():
    cells = np.full((300, 1300), UNKNOWN, dtype=np.uint8)
    cells[:, :5] = FREE
    cells[0, :5] = OCCUPIED
    inner = Quadrants()
    model = ResampledPredictor(inner, 0.1, large="downscale")
    out = model.predict(cells)
    assert len(inner.calls) == 1 and len(inner.calls[0]) == 1  # one piece, not tiles
    # coarse 60 x 260 at 0.5 m, larger than the limit 256: brought down by 2 to 30 x 130
    assert inner.calls[0][0].shape == (30, 130)
    assert out.shape == (1, 300, 1300)
    # the left half of the whole map (where the stand-in says 0.9), not the left of each tile
    assert np.allclose(out[0, 100, 10:640], 0.9) and np.allclose(out[0, 100, 660:], 0.1)
    assert (out[:, cells == OCCUPIED] == 1.0).all() and (out[:, cells == FREE] == 0.0).all()
    tiled = ResampledPredictor(Quadrants(), 0.1).predict(cells)
    assert not np.allclose(tiled[0, 100, 660:], 0.1)  # tiles each have their own left half


def test_large_mode_is_checked():
    with pytest.raises(InputError, match="large"):
        ResampledPredictor(Recording(), 0.1, large="shrink")


def test_downsample_and_back_to_fine_match_a_block_by_block_reference():
    """Every coarse cell from its own block (unknown beyond the edge; known when at least half
    is known; occupied when known and any cell is), and back on the fine grid each fine cell
    takes its block's clipped probability unless it is observed."""
    rng = np.random.default_rng(4)
    for shape, f in (((37, 29), 3), ((40, 40), 4), ((9, 31), 2), ((5, 5), 7)):
        cells = rng.choice([0, 1, 2], size=shape, p=[0.4, 0.4, 0.2]).astype(np.uint8)
        got = downsample_cells(cells, f)
        nr, nc = -(-shape[0] // f), -(-shape[1] // f)
        assert got.shape == (nr, nc)
        for i in range(nr):
            for j in range(nc):
                block = np.zeros((f, f), np.uint8)  # unknown beyond the edge
                part = cells[i * f:(i + 1) * f, j * f:(j + 1) * f]
                block[:part.shape[0], :part.shape[1]] = part
                known = np.count_nonzero(block) * 2 >= f * f
                want = (2 if (block == 2).any() else 1) if known else 0
                assert got[i, j] == want
        probs = (rng.random((2, nr, nc)) * 1.4 - 0.2).astype(np.float32)
        up = ResampledPredictor._back_to_fine(probs, cells, f)
        assert up.shape == (2, *shape) and up.dtype == np.float32
        rows, cols = np.indices(shape)
        want = np.clip(probs[:, rows // f, cols // f], 0.0, 1.0)
        want[:, cells == 2], want[:, cells == 1] = 1.0, 0.0
        assert np.array_equal(up, want)
