"""Map files from a fault probe: headers that cost memory before they are refused, valid images
that were refused, and image paths or metadata that ended in a traceback."""

from __future__ import annotations

import io
import os
import zipfile

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from genexplore.world.mapio import load_map, load_map_bundle, save_map
from tests.helpers.files import npy_header, peak_bytes

YAML_KEYS = "resolution: 0.5\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"




def _refused(path, match):
    def load():
        with pytest.raises(InputError, match=match) as info:
            load_map(path)
        assert "\n" not in str(info.value)

    return load


# -- 2. headers: dtype and bytes checked before anything is allocated --------------------------
def test_a_wide_dtype_npy_header_in_a_sparse_file_is_refused_before_allocating(tmp_path):
    path = tmp_path / "wide.npy"
    header = npy_header((2000, 2000), "V120")  # 4 M cells (within the cell limit), 480 MB
    with open(path, "wb") as fh:
        fh.write(header)
        fh.truncate(len(header) + 2000 * 2000 * 120)  # sparse: the size the header implies
    peak = peak_bytes(_refused(path, r"map file .*wide.npy: cells must have dtype uint8.*got dtype \|V120"))
    assert peak < 20_000_000


@pytest.mark.parametrize("dtype", ["V100000", "float64"])
def test_an_npy_header_beyond_the_file_is_refused_with_one_line(tmp_path, dtype):
    path = tmp_path / "big.npy"
    path.write_bytes(npy_header((5000, 5000), dtype) + bytes(64))  # a MemoryError once
    peak = peak_bytes(_refused(path, rf"big.npy: cells must have dtype uint8.*got dtype \|?{dtype[:1]}"))
    assert peak < 20_000_000


def test_npz_members_have_dtype_and_bytes_checked_before_allocating(tmp_path):
    cells = npy_header((5000, 5000), "V100000") + bytes(64)
    with zipfile.ZipFile(tmp_path / "wide.npz", "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("cells.npy", cells)
    peak = peak_bytes(_refused(tmp_path / "wide.npz", r"wide.npz: array cells must have dtype uint8"))
    assert peak < 20_000_000
    # uint8 cells declared beyond the member's bytes: refused as damaged, not read
    with zipfile.ZipFile(tmp_path / "short.npz", "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("cells.npy", npy_header((5000, 5000), np.uint8) + bytes(64))
    _refused(tmp_path / "short.npz", r"short.npz: array cells is truncated or damaged: its header "
                                     r"declares shape \(5000, 5000\) of uint8 \(25000000 bytes\)")()
    # labels of a wide dtype are refused by their header too
    with zipfile.ZipFile(tmp_path / "labels.npz", "w") as zf:
        zf.writestr("cells.npy", npy_header((2, 2), np.uint8) + bytes([1, 1, 1, 1]))
        zf.writestr("labels.npy", npy_header((2, 2), "V100000") + bytes(64))
    _refused(tmp_path / "labels.npz", r"labels.npz: array labels must be non-negative integers.*V100000")()


def test_a_zip_member_claiming_more_than_deflate_can_expand_is_refused(tmp_path):
    path = tmp_path / "m.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("cells.npy", npy_header((40, 40), np.uint8) + bytes([FREE]) * 1600)
        stored = zf.getinfo("cells.npy").compress_size
    raw = bytearray(path.read_bytes())
    # raise the uncompressed size in the central directory record to 2 GB
    at = raw.rfind(b"PK\x01\x02")
    assert raw[at + 46: at + 46 + len("cells.npy")] == b"cells.npy"
    raw[at + 24: at + 28] = (2_000_000_000).to_bytes(4, "little")
    path.write_bytes(bytes(raw))
    _refused(path, rf"m.npz: array cells claims 2000000000 bytes from {stored} stored")()


def test_valid_npy_and_npz_maps_still_load(tmp_path):
    cells = np.random.default_rng(0).choice([UNKNOWN, FREE, OCCUPIED], size=(7, 9)).astype(np.uint8)
    grid = OccupancyGrid(cells, 0.5)
    labels = np.where(cells == OCCUPIED, 2, 0).astype(np.int64)
    for name, kw in (("m.npy", {}), ("m.npz", {"labels": labels, "metadata": {"a": [1, {"b": 2}]}})):
        bundle = load_map_bundle(save_map(tmp_path / name, grid, **kw))
        np.testing.assert_array_equal(bundle.grid.cells, cells)
    assert bundle.metadata == {"a": [1, {"b": 2}]}
    np.testing.assert_array_equal(bundle.labels, labels)


# -- 3. valid images that were refused ---------------------------------------------------------
def _yaml(tmp_path, image: str, name: str = "m.yaml"):
    path = tmp_path / name
    path.write_text(f"image: {image}\n" + YAML_KEYS)
    return path


def test_a_1_bit_png_map_is_read_black_occupied_white_free(tmp_path):
    from PIL import Image

    white = np.zeros((4, 6), bool)
    white[:, 3:] = True
    Image.fromarray(white).save(tmp_path / "bits.png")
    assert Image.open(tmp_path / "bits.png").mode == "1"
    grid = load_map(_yaml(tmp_path, "bits.png"))
    expect = np.where(white, FREE, OCCUPIED)[::-1]  # image rows top first, grid rows bottom first
    np.testing.assert_array_equal(grid.cells, expect)


@pytest.mark.parametrize("maxval", [65535, 1000])
def test_a_16_bit_binary_pgm_map_is_thresholded_like_an_8_bit_one(tmp_path, maxval):
    # per map_server: p = (maxval - v) / maxval; occupied above 0.65, free below 0.196
    v = np.array([[0, maxval, maxval // 2], [maxval, maxval, 0]], dtype=">u2")
    (tmp_path / "deep.pgm").write_bytes(f"P5\n3 2\n{maxval}\n".encode() + v.tobytes())
    grid = load_map(_yaml(tmp_path, "deep.pgm"))
    expect = np.array([[OCCUPIED, FREE, UNKNOWN], [FREE, FREE, OCCUPIED]], np.uint8)[::-1]
    np.testing.assert_array_equal(grid.cells, expect)
    # the same picture as an 8-bit PGM gives the same map
    (tmp_path / "flat.pgm").write_bytes(b"P5\n3 2\n255\n" + bytes([0, 255, 127, 255, 255, 0]))
    np.testing.assert_array_equal(load_map(_yaml(tmp_path, "flat.pgm", "flat.yaml")).cells, expect)


# -- 4. image paths and metadata that ended in a traceback -------------------------------------
def test_an_image_path_with_a_nul_byte_is_one_line(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text('image: "a\\0b.pgm"\n' + YAML_KEYS)
    _refused(path, r"map file .*m.yaml: image '.*a\\x00b.pgm' is not a valid path \(it holds a NUL byte\)")()


def test_an_image_name_longer_than_name_max_is_one_line(tmp_path):
    path = _yaml(tmp_path, "x" * 300 + ".pgm")
    _refused(path, r"map file .*m.yaml: image .*xxx.pgm cannot be opened \(File name too long\)")()


def test_an_image_symlink_loop_is_one_line(tmp_path):
    os.symlink(tmp_path / "b.pgm", tmp_path / "a.pgm")
    os.symlink(tmp_path / "a.pgm", tmp_path / "b.pgm")
    _refused(_yaml(tmp_path, "a.pgm"), r"map file .*m.yaml: image .*a.pgm cannot be opened \(Too many levels")()


@pytest.mark.parametrize("depth", [100_000, 200])
def test_npz_metadata_nested_too_deep_is_one_line(tmp_path, depth):
    # 1e5 levels: a RecursionError in the parser once; 200: parsed, but too deep to walk safely
    with zipfile.ZipFile(tmp_path / "deep.npz", "w") as zf:
        zf.writestr("cells.npy", npy_header((2, 2), np.uint8) + bytes([1, 1, 1, 1]))
        buf = io.BytesIO()
        np.save(buf, np.asarray('{"a": ' + "[" * depth + "]" * depth + "}"))
        zf.writestr("metadata.npy", buf.getvalue())
    _refused(tmp_path / "deep.npz", r"map file .*deep.npz: metadata is nested more than 64 levels deep")()
    # a nesting below the limit is read
    with zipfile.ZipFile(tmp_path / "ok.npz", "w") as zf:
        zf.writestr("cells.npy", npy_header((2, 2), np.uint8) + bytes([1, 1, 1, 1]))
        buf = io.BytesIO()
        np.save(buf, np.asarray('{"a": ' + "[" * 60 + "]" * 60 + "}"))
        zf.writestr("metadata.npy", buf.getvalue())
    meta = load_map_bundle(tmp_path / "ok.npz").metadata["a"]
    for _ in range(59):
        assert isinstance(meta, list) and len(meta) == 1
        meta = meta[0]
    assert meta == []
