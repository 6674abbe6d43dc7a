"""Tests for genexplore.predictors.encoding: image/mask encoding, decoding and training targets."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.predictors.encoding import (
    EncodedMap,
    area_matrix,
    bilinear_matrix,
    decode,
    encode,
    truth_to_image,
)
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid


def random_observed(shape, seed=0, p_unknown=0.4):
    rng = np.random.default_rng(seed)
    cells = rng.choice([UNKNOWN, FREE, OCCUPIED], size=shape, p=[p_unknown, 0.5, 0.5 - p_unknown])
    return cells.astype(np.uint8)


@pytest.mark.parametrize(
    "shape,size",
    [((200, 200), 64), ((200, 200), 128), ((200, 200), 256), ((200, 200), 512),
     ((200, 200), 200), ((150, 200), 128), ((200, 90), 64), ((37, 53), 128), ((300, 300), 128)],
)
def test_round_trip_restores_known_cells(shape, size):
    cells = random_observed(shape, seed=size + shape[0])
    enc = encode(OccupancyGrid(cells), size)
    assert enc.image.shape == enc.mask.shape == (size, size)
    assert enc.image.dtype == enc.mask.dtype == np.float32
    rng = np.random.default_rng(1)
    prob = rng.random((size, size)).astype(np.float32)
    out = decode(prob, enc)
    assert out.shape == shape and out.dtype == np.float32
    assert np.all(out[cells == OCCUPIED] == 1.0)
    assert np.all(out[cells == FREE] == 0.0)
    assert out.min() >= 0.0 and out.max() <= 1.0
    # Unknown cells carry the model's output, not a restored value.
    unknown = cells == UNKNOWN
    assert 0.05 < out[unknown].mean() < 0.95


def test_decode_batched_matches_single_and_accepts_observed_grid():
    cells = random_observed((120, 200), seed=3)
    enc = encode(cells, 128)
    prob = np.random.default_rng(2).random((4, 128, 128))
    out = decode(prob, enc)
    assert out.shape == (4, 120, 200)
    for k in range(4):
        np.testing.assert_allclose(out[k], decode(prob[k], enc), atol=1e-6)
    np.testing.assert_array_equal(decode(prob, cells), out)


def test_constant_prediction_decodes_to_constant_on_unknown():
    cells = np.zeros((200, 200), np.uint8)
    cells[:50] = FREE
    out = decode(np.full((128, 128), 0.3), encode(cells, 128))
    np.testing.assert_allclose(out[50:], 0.3, atol=1e-6)
    assert np.all(out[:50] == 0.0)


def test_area_matrix_is_exact_area_average():
    a = area_matrix(200, 128)
    np.testing.assert_allclose(a.sum(axis=1), 1.0)
    # Each input cell contributes its full area: column sums equal 128 / 200.
    np.testing.assert_allclose(a.sum(axis=0), 128 / 200)
    # Integer factor: plain block means.
    b = area_matrix(200, 100)
    img = np.random.default_rng(0).random((200, 200))
    np.testing.assert_allclose(b @ img @ b.T, img.reshape(100, 2, 100, 2).mean(axis=(1, 3)))


@pytest.mark.parametrize("n_in,n_out", [(64, 200), (128, 200), (128, 150), (256, 300)])
def test_bilinear_matrix_matches_skimage_order1(n_in, n_out):
    from skimage.transform import resize

    img = np.random.default_rng(n_in).random((n_in, n_in))
    u = bilinear_matrix(n_in, n_out).astype(np.float64)
    expected = resize(img, (n_out, n_out), order=1, mode="edge", anti_aliasing=False)
    np.testing.assert_allclose(u @ img @ u.T, expected, atol=1e-6)


def test_encode_values_fully_known_and_unknown():
    cells = np.full((200, 200), FREE, np.uint8)
    cells[:, 100:] = OCCUPIED
    cells[150:, :] = UNKNOWN
    enc = encode(cells, 100)
    assert np.all(enc.image[:70, :50] == 1.0)  # free is white
    assert np.all(enc.image[:70, 50:] == 0.0)  # occupied is black
    assert np.all(enc.image[76:] == 0.5)  # unknown is gray
    assert np.all(enc.mask[:75] == 0.0) and np.all(enc.mask[75:] == 1.0)


def test_one_cell_wall_survives_downsampling_to_128():
    # For every wall position, some pixel on the wall is clearly darker than free space.
    for col in range(200):
        cells = np.full((200, 200), FREE, np.uint8)
        cells[:, col] = OCCUPIED
        img = encode(cells, 128).image
        assert img[64].min() <= 0.69, col
    # Nearest-neighbour sampling would lose some of these walls: the area rule is needed.
    idx = np.floor((np.arange(128) + 0.5) * 200 / 128).astype(int)
    assert len(set(range(200)) - set(idx.tolist())) > 50


def test_wall_bordering_unknown_stays_black():
    cells = np.full((200, 200), UNKNOWN, np.uint8)
    cells[:, :100] = FREE
    cells[:, 100] = OCCUPIED  # seen wall face; behind it unknown
    enc = encode(cells, 128)
    col = int(100 * 128 / 200)
    assert enc.image[:, col].max() < 0.7  # wall pixel dark, averaged over known cells only
    assert np.all(enc.image[:, col + 2:] == 0.5)


def test_mask_semantics_half_rule():
    # 2x downsampling: a pixel covers 2x2 cells; 2 of 4 unknown -> masked, 1 of 4 -> not.
    cells = np.full((4, 4), FREE, np.uint8)
    cells[0, 0] = UNKNOWN  # pixel (0,0): 1/4 unknown
    cells[0, 2:4] = UNKNOWN  # pixel (0,1): 2/4 unknown
    cells[2:4, 0:2] = UNKNOWN  # pixel (1,0): fully unknown
    cells[2, 2] = OCCUPIED  # pixel (1,1): known, 1/4 occupied
    enc = encode(cells, 2)
    np.testing.assert_array_equal(enc.mask, [[0, 1], [1, 0]])
    np.testing.assert_allclose(enc.image, [[1.0, 1.0], [0.5, 0.75]])


def test_non_square_padding_is_known_free_and_cropped():
    cells = np.full((100, 200), OCCUPIED, np.uint8)
    enc = encode(cells, 200)
    assert enc.source_shape == (100, 200) and enc.padded_side == 200
    assert np.all(enc.image[:100] == 0.0) and np.all(enc.image[100:] == 1.0)
    assert np.all(enc.mask == 0.0)
    target = truth_to_image(cells, 100)
    assert np.all(target[:50] == 1.0) and np.all(target[50:] == 0.0)


def test_upsampling_model_larger_than_map():
    cells = random_observed((64, 64), seed=5)
    enc = encode(cells, 128)
    # Each cell becomes a 2x2 block.
    np.testing.assert_array_equal(enc.mask[::2, ::2], (cells == UNKNOWN).astype(np.float32))
    prob = np.kron(np.random.default_rng(0).random((64, 64)), np.ones((2, 2)))
    out = decode(prob, enc)
    unknown = cells == UNKNOWN
    np.testing.assert_allclose(out[unknown], prob[::2, ::2][unknown], atol=1e-6)


def test_truth_to_image_area_fraction():
    cells = np.full((200, 200), FREE, np.uint8)
    cells[:100] = OCCUPIED
    t = truth_to_image(cells, 128)
    assert t.dtype == np.float32 and t.shape == (128, 128)
    assert np.all(t[:63] == 1.0) and np.all(t[65:] == 0.0)
    np.testing.assert_allclose(t.mean(), 0.5, atol=1e-6)
    with pytest.raises(ValueError, match="unknown"):
        truth_to_image(np.zeros((4, 4), np.uint8), 2)


@pytest.mark.parametrize("size", [0, -3, 1.5, "128", True, None])
def test_bad_size(size):
    with pytest.raises(ValueError, match="size"):
        encode(np.zeros((8, 8), np.uint8), size)


def test_bad_inputs():
    with pytest.raises(ValueError, match="dtype"):
        encode(np.zeros((8, 8), np.float32), 4)
    with pytest.raises(ValueError, match="2-D"):
        encode(np.zeros((2, 8, 8), np.uint8), 4)
    with pytest.raises(ValueError, match="value 7"):
        encode(np.full((8, 8), 7, np.uint8), 4)
    enc = encode(np.zeros((8, 8), np.uint8), 4)
    assert isinstance(enc, EncodedMap)
    bad = np.zeros((4, 4))
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        decode(bad, enc)
    with pytest.raises(ValueError, match="resolution"):
        decode(np.zeros((8, 8)), enc)
    with pytest.raises(ValueError, match="square"):
        decode(np.zeros((4, 5)), enc)
    with pytest.raises(ValueError, match="floating"):
        decode(np.zeros((4, 4), np.uint8), enc)
    with pytest.raises(ValueError, match="shape"):
        decode(np.zeros((4, 4)), enc, np.zeros((9, 9), np.uint8))
