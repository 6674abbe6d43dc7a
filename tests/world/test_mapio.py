"""Tests for genexplore.world.mapio: ROS map_server YAML + PGM/PNG, and .npz/.npy maps."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from genexplore.world.mapio import MapBundle, labels_path, load_map, load_map_bundle, save_map
from tests.helpers.files import PGM_MAGIC, npy_header, pgm_bytes, png_header


@pytest.fixture
def grid() -> OccupancyGrid:
    rng = np.random.default_rng(0)
    cells = rng.choice([UNKNOWN, FREE, OCCUPIED], size=(30, 45)).astype(np.uint8)
    return OccupancyGrid(cells, 0.25, (-3.5, 2.0))


@pytest.fixture
def labels(grid) -> np.ndarray:
    return np.where(grid.cells == OCCUPIED, 3, 0).astype(np.int32)


META = {"generator": "genexplore.world.town", "version": "town-v1", "seed": 7}


@pytest.mark.parametrize("fmt", ["pgm", "png"])
def test_yaml_round_trip(tmp_path, grid, labels, fmt):
    path = save_map(tmp_path / "town.yaml", grid, labels=labels, metadata=META, image_format=fmt)
    assert path == tmp_path / "town.yaml"
    assert (tmp_path / f"town.{fmt}").is_file() and labels_path(path).is_file()
    bundle = load_map_bundle(path)
    assert isinstance(bundle, MapBundle)
    assert bundle.grid == grid
    np.testing.assert_array_equal(bundle.labels, labels)
    assert bundle.labels.dtype == np.int32
    assert bundle.metadata == META
    assert load_map(path) == grid
    doc = yaml.safe_load(path.read_text())
    assert doc["image"] == f"town.{fmt}" and doc["mode"] == "trinary"
    assert doc["origin"] == [-3.5, 2.0, 0.0] and doc["resolution"] == 0.25
    assert doc["genexplore"] == META
    # Leftover temporary files would mean a non-atomic write.
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["town.yaml", f"town.{fmt}", "town.labels.npz"]
    )


def test_ros_pixel_values_and_top_row_first(tmp_path):
    import imageio.v3 as iio

    cells = np.full((4, 3), FREE, np.uint8)
    cells[-1] = OCCUPIED  # the grid's last row is the top of the map
    cells[0, 0] = UNKNOWN
    save_map(tmp_path / "m.yaml", OccupancyGrid(cells))
    img = iio.imread(tmp_path / "m.pgm")
    assert img.dtype == np.uint8 and img.shape == (4, 3)
    np.testing.assert_array_equal(img[0], [0, 0, 0])  # PGM top row = grid's last row
    assert img[-1, 0] == 205 and img[-1, 1] == 254
    assert (tmp_path / "m.pgm").read_bytes().startswith(PGM_MAGIC)


def test_yaml_without_labels_or_metadata(tmp_path, grid, labels):
    path = save_map(tmp_path / "m.yml", grid, labels=labels)
    save_map(path, grid)  # rewriting without labels removes the stale sidecar
    bundle = load_map_bundle(path)
    assert bundle.labels is None and bundle.metadata == {} and bundle.grid == grid


def test_reads_foreign_ros_maps(tmp_path):
    """A user's map: negate, scale mode with alpha, RGB, raw mode, absolute image path."""
    import imageio.v3 as iio

    gray = np.array([[0, 100, 205, 254, 255]], np.uint8)  # top row first
    iio.imwrite(tmp_path / "g.png", gray)

    def write(name, **keys):
        doc = {"image": "g.png", "resolution": 0.05, "origin": [1.0, 2.0, 0.0], "negate": 0,
               "occupied_thresh": 0.65, "free_thresh": 0.196}
        doc.update(keys)
        (tmp_path / name).write_text(yaml.safe_dump(doc))
        return load_map(tmp_path / name)

    g = write("a.yaml")
    np.testing.assert_array_equal(g.cells[0], [OCCUPIED, UNKNOWN, UNKNOWN, FREE, FREE])
    assert g.resolution_m == 0.05 and g.origin_m == (1.0, 2.0)
    g = write("b.yaml", negate=1)
    np.testing.assert_array_equal(g.cells[0], [FREE, UNKNOWN, OCCUPIED, OCCUPIED, OCCUPIED])
    iio.imwrite(tmp_path / "rgb.png", np.stack([gray] * 3, axis=-1))
    g = write("c.yaml", image=str(tmp_path / "rgb.png"))
    np.testing.assert_array_equal(g.cells[0], [OCCUPIED, UNKNOWN, UNKNOWN, FREE, FREE])
    rgba = np.concatenate([np.stack([gray] * 3, -1), np.full((1, 5, 1), 255, np.uint8)], -1)
    rgba[0, 4, 3] = 0  # transparent -> unknown in scale mode
    iio.imwrite(tmp_path / "rgba.png", rgba)
    g = write("d.yaml", image="rgba.png", mode="scale")
    np.testing.assert_array_equal(g.cells[0], [OCCUPIED, UNKNOWN, UNKNOWN, FREE, UNKNOWN])
    iio.imwrite(tmp_path / "raw.png", np.array([[0, 100, 255, 50]], np.uint8))
    g = write("e.yaml", image="raw.png", mode="raw")
    np.testing.assert_array_equal(g.cells[0], [FREE, OCCUPIED, UNKNOWN, UNKNOWN])


def test_metadata_is_stored_as_plain_types(tmp_path, grid):
    md = {"seed": np.int64(3), "size_m": (10.0, 20.0), "nested": {"v": np.float32(0.5)}}
    for name in ("m.yaml", "m.npz"):
        back = load_map_bundle(save_map(tmp_path / name, grid, metadata=md)).metadata
        assert back == {"seed": 3, "size_m": [10.0, 20.0], "nested": {"v": 0.5}}


def test_npz_round_trip(tmp_path, grid, labels):
    path = save_map(tmp_path / "m.npz", grid, labels=labels, metadata=META)
    bundle = load_map_bundle(path)
    assert bundle.grid == grid and bundle.metadata == META
    np.testing.assert_array_equal(bundle.labels, labels)
    bare = load_map_bundle(save_map(tmp_path / "bare.npz", grid))
    assert bare.labels is None and bare.metadata == {} and bare.grid == grid


def test_npy_round_trip(tmp_path, grid):
    path = save_map(tmp_path / "m.npy", grid)
    g = load_map(path)
    np.testing.assert_array_equal(g.cells, grid.cells)
    assert g.resolution_m == 0.5 and g.origin_m == (0.0, 0.0)
    with pytest.raises(ValueError, match="cells only"):
        save_map(tmp_path / "x.npy", grid, metadata={"a": 1})


def good_yaml(tmp_path, grid, **changes):
    path = save_map(tmp_path / "m.yaml", grid)
    doc = yaml.safe_load(path.read_text())
    for key, value in changes.items():
        if value is None:
            doc.pop(key)
        else:
            doc[key] = value
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize(
    "changes,match",
    [
        ({"image": None}, "missing key.*image"),
        ({"resolution": None, "origin": None}, "missing key.*resolution, origin"),
        ({"resolution": 0.0}, r"resolution must be in \[0.001, 1000\]"),
        ({"resolution": -1}, r"resolution must be in \[0.001, 1000\]"),
        ({"resolution": "fine"}, "resolution must be a number, got 'fine'"),
        # nonsense that was once accepted: cell sizes far outside 1 mm .. 1 km
        ({"resolution": 1e-300}, r"resolution must be in \[0.001, 1000\], got 1e-300"),
        ({"resolution": 1e300}, r"resolution must be in \[0.001, 1000\], got 1e\+300"),
        ({"resolution": "1e300"}, r"resolution must be in \[0.001, 1000\]"),
        ({"resolution": float("nan")}, "resolution must be a finite number"),
        ({"resolution": "nan"}, "resolution must be a finite number"),
        ({"origin": [1e308, -1e308, 0]}, r"origin x must be in \[-1e\+07, 1e\+07\]"),
        ({"origin": [0, "abc", 0]}, "origin y must be a number, got 'abc'"),
        ({"origin": [0, 0, True]}, "origin yaw must be a number, got True"),
        ({"occupied_thresh": "abc"}, "occupied_thresh must be a number, got 'abc'"),
        # ROS map_server reads negate as an integer and refuses true/false
        ({"negate": True}, r"negate \(0 or 1, as in ROS map_server\) must be an integer"),
        ({"negate": 1.0}, "negate"),
        ({"mode": ["trinary"]}, "unknown mode"),
        ({"occupied_thresh": 0.1, "free_thresh": 0.5}, "must be below occupied_thresh"),
        ({"occupied_thresh": 1.5}, r"\[0, 1\]"),
        ({"free_thresh": -0.1}, r"\[0, 1\]"),
        ({"mode": "fancy"}, "unknown mode 'fancy'"),
        ({"origin": [0, 0]}, r"origin must be \[x, y, yaw\]"),
        ({"origin": [0, 0, 0.5]}, "yaw"),
        ({"negate": 2}, "negate"),
        ({"genexplore": [1, 2]}, "genexplore must be a mapping"),
    ],
)
def test_malformed_yaml_refused_with_one_line(tmp_path, grid, changes, match):
    path = good_yaml(tmp_path, grid, **changes)
    with pytest.raises(ValueError, match=match) as info:
        load_map(path)
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg


def test_bad_files_refused(tmp_path, grid, labels):
    with pytest.raises(FileNotFoundError, match="not found"):
        load_map(tmp_path / "absent.yaml")
    with pytest.raises(ValueError, match="unknown extension"):
        load_map(tmp_path / "m.txt")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="YAML mapping"):
        load_map(tmp_path / "list.yaml")
    (tmp_path / "bad.yaml").write_text("image: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_map(tmp_path / "bad.yaml")

    path = save_map(tmp_path / "m.yaml", grid, labels=labels)
    image = tmp_path / "m.pgm"
    data = image.read_bytes()
    image.write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(ValueError, match="m.pgm is not a readable image") as info:
        load_map(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    image.write_bytes(b"this is not an image at all")
    with pytest.raises(ValueError, match=r"m.pgm is not an image file \(its header matches none of PNG") as info:
        load_map(path)
    assert "this is" not in str(info.value)  # no file content in messages
    with pytest.raises(ValueError, match="not an image file"):
        load_map(path)
    image.unlink()
    with pytest.raises(FileNotFoundError, match="image .*m.pgm not found"):
        load_map(path)

    path = save_map(tmp_path / "n.yaml", grid, labels=labels)
    np.savez(labels_path(path), labels=labels[:-1])
    with pytest.raises(ValueError, match="labels file .* has shape"):
        load_map_bundle(path)
    labels_path(path).write_bytes(b"garbage")
    with pytest.raises(ValueError, match="labels file .* not a readable .npz"):
        load_map_bundle(path)

    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="junk.npz is not a readable .npz"):
        load_map(tmp_path / "junk.npz")
    np.savez(tmp_path / "nocells.npz", other=np.zeros(3))
    with pytest.raises(ValueError, match="no 'cells'"):
        load_map(tmp_path / "nocells.npz")
    np.savez(tmp_path / "badcells.npz", cells=np.full((3, 3), 9, np.uint8))
    with pytest.raises(ValueError, match="badcells.npz.*value 9"):
        load_map(tmp_path / "badcells.npz")
    np.savez(tmp_path / "badres.npz", cells=grid.cells, resolution_m=-1.0)
    with pytest.raises(ValueError, match="resolution_m"):
        load_map(tmp_path / "badres.npz")
    (tmp_path / "junk.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(ValueError, match="junk.npy is not a readable .npy"):
        load_map(tmp_path / "junk.npy")


def test_failed_writes_leave_nothing(tmp_path, grid, labels, monkeypatch):
    with pytest.raises(ValueError, match="labels shape"):
        save_map(tmp_path / "a.yaml", grid, labels=labels[:, :-1])
    with pytest.raises(ValueError, match="not JSON/YAML-serialisable"):
        save_map(tmp_path / "b.yaml", grid, metadata={"x": object()})
    with pytest.raises(ValueError, match="not JSON/YAML-serialisable"):
        save_map(tmp_path / "c.npz", grid, metadata={"x": object()})
    with pytest.raises(ValueError, match="must be a dict"):
        save_map(tmp_path / "c.npz", grid, metadata=[1])
    with pytest.raises(ValueError, match="image_format"):
        save_map(tmp_path / "d.yaml", grid, image_format="jpg")
    with pytest.raises(ValueError, match="OccupancyGrid"):
        save_map(tmp_path / "e.yaml", grid.cells)
    assert list(tmp_path.iterdir()) == []

    # An error while the YAML itself is written leaves the old map intact and no temp files.
    path = save_map(tmp_path / "m.yaml", grid)
    before = path.read_text()

    def boom(self, *a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(type(path), "write_text", boom)
    with pytest.raises(OSError, match="disk full"):
        save_map(path, OccupancyGrid(np.zeros((2, 2), np.uint8)))
    monkeypatch.undo()
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pgm", "m.yaml"]


# --------------------------------------------------------------------------------------------
# hostile or broken inputs: files that cost gigabytes, paths that are no image, values out of range
# --------------------------------------------------------------------------------------------
BILLION_LAUGHS = """\
a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
image: m.pgm
resolution: 0.5
origin: [0, 0, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
genexplore: *i
"""


def test_yaml_aliases_and_deep_nesting_refused(tmp_path):
    from genexplore.world.mapio import MAX_YAML_BYTES, read_yaml_file

    path = tmp_path / "laughs.yaml"
    path.write_text(BILLION_LAUGHS)
    with pytest.raises(ValueError, match=r"laughs.yaml is not valid YAML \(YAML aliases \(\*a\) "
                                         r"are not allowed at line 2") as info:
        load_map(path)
    assert "\n" not in str(info.value)
    # a merge key is an alias too
    (tmp_path / "merge.yaml").write_text("base: &b {x: 1}\nother:\n  <<: *b\n")
    with pytest.raises(ValueError, match="aliases"):
        read_yaml_file(tmp_path / "merge.yaml", "--config file")
    # an anchor alone is harmless and stays readable
    (tmp_path / "anchor.yaml").write_text("base: &b {x: 1}\n")
    assert read_yaml_file(tmp_path / "anchor.yaml") == {"base": {"x": 1}}
    (tmp_path / "deep.yaml").write_text("[" * 100_000)
    with pytest.raises(ValueError, match="deep.yaml is not valid YAML .*nesting deeper than"):
        load_map(tmp_path / "deep.yaml")
    (tmp_path / "deep.json").write_text('{"a": ' * 50 + "1" + "}" * 50)
    with pytest.raises(ValueError, match="--config file .*deep.json.*nesting deeper"):
        read_yaml_file(tmp_path / "deep.json", "--config file")
    big = tmp_path / "big.yaml"
    big.write_text("x: " + "a" * MAX_YAML_BYTES + "\n")
    with pytest.raises(ValueError, match=f"big.yaml is larger than {MAX_YAML_BYTES} bytes"):
        load_map(big)


def test_non_utf8_yaml_names_the_file(tmp_path):
    path = tmp_path / "latin.yaml"
    path.write_bytes(b"image: caf\xe9.pgm\n")
    with pytest.raises(ValueError, match=r"map file .*latin.yaml is not UTF-8 text \(byte 0xe9 "
                                         r"at offset 10\)"):
        load_map(path)


@pytest.mark.parametrize("image,header", [
    ("big.png", png_header(12000, 12000)),  # once took 3.8 GB
    ("bigger.png", png_header(20000, 20000)),  # beyond Pillow's own bomb limit
    ("just.png", png_header(5001, 5000)),  # just over 25 M cells
    ("big.pgm", pgm_bytes(12000, 12000, bytes(64))),
], ids=["png-12000", "png-20000", "png-5001x5000", "pgm-12000"])
def test_image_declaring_too_many_cells_refused_before_decoding(tmp_path, grid, image, header):
    from genexplore.world.grid import MAX_CELLS

    path = good_yaml(tmp_path, grid, image=image)
    (tmp_path / image).write_bytes(header)
    with pytest.raises(ValueError, match=f"{image} .*more than the limit of {MAX_CELLS} cells") \
            as info:
        load_map(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_image_must_be_a_regular_image_file(tmp_path, grid):
    import os

    cases = {
        "/dev/zero": "image /dev/zero is not a regular file",
        ".": "image .* is a folder, not a file",
        "/etc/passwd": r"image /etc/passwd is not an image file \(its header matches none",
    }
    fifo = tmp_path / "pipe.pgm"
    os.mkfifo(fifo)  # opening it would block: it must be refused from its stat alone
    cases[str(fifo)] = "pipe.pgm is not a regular file"
    for image, match in cases.items():
        path = good_yaml(tmp_path, grid, image=image)
        with pytest.raises(ValueError, match=match) as info:
            load_map(path)
        assert str(path) in str(info.value) and "\n" not in str(info.value)
    # ROS allows absolute image paths; a real image there is read
    (tmp_path / "sub").mkdir()
    path = save_map(tmp_path / "sub" / "m.yaml", grid)
    abs_yaml = good_yaml(tmp_path, grid, image=str(tmp_path / "sub" / "m.pgm"))
    assert load_map(abs_yaml) == load_map(path)
    # the map file itself must be a regular file too
    os.mkfifo(tmp_path / "pipe.npy")
    with pytest.raises(ValueError, match="pipe.npy is not a regular file"):
        load_map(tmp_path / "pipe.npy")
    (tmp_path / "dir.yaml").mkdir()
    with pytest.raises(ValueError, match="dir.yaml is a folder"):
        load_map(tmp_path / "dir.yaml")


def test_numeric_strings_accepted_like_map_server(tmp_path, grid):
    # PyYAML reads 5e-2 (no dot) as text; map_server (yaml-cpp) reads it as 0.05
    path = save_map(tmp_path / "m.yaml", grid)
    text = path.read_text().replace("resolution: 0.25", "resolution: 5e-2")
    text = text.replace("negate: 0", "negate: '0'").replace("free_thresh: 0.196", "free_thresh: 19e-2")
    path.write_text(text)
    assert yaml.safe_load(text)["resolution"] == "5e-2"
    g = load_map(path)
    assert g.resolution_m == 0.05 and g.shape == grid.shape
    np.testing.assert_array_equal(g.cells, grid.cells)


def test_npy_and_npz_headers_checked_before_loading(tmp_path):
    import zipfile

    from genexplore.world.grid import MAX_CELLS

    huge = npy_header((200_000, 200_000), np.float64)
    assert len(huge) < 300  # a 228-byte file that once raised _ArrayMemoryError
    (tmp_path / "huge.npy").write_bytes(huge)
    with pytest.raises(ValueError, match=r"huge.npy: cells of 200000 x 200000 = 4e\+10 cells is "
                                         f"more than the limit of {MAX_CELLS}"):
        load_map(tmp_path / "huge.npy")
    (tmp_path / "cube.npy").write_bytes(npy_header((4, 4, 4), np.uint8) + bytes(64))
    with pytest.raises(ValueError, match=r"cube.npy: cells must be 2-D .*\(4, 4, 4\)"):
        load_map(tmp_path / "cube.npy")
    with zipfile.ZipFile(tmp_path / "huge.npz", "w") as zf:
        zf.writestr("cells.npy", huge)
    with pytest.raises(ValueError, match="huge.npz: array cells of 200000 x 200000"):
        load_map(tmp_path / "huge.npz")
    with zipfile.ZipFile(tmp_path / "meta.npz", "w") as zf:
        zf.writestr("cells.npy", npy_header((2, 2), np.uint8) + bytes(4))
        zf.writestr("metadata.npy", npy_header((10**9,), "U100"))
    with pytest.raises(ValueError, match="meta.npz: array metadata declares shape"):
        load_map(tmp_path / "meta.npz")
    # a truncated .npy is refused, not zero-filled
    (tmp_path / "short.npy").write_bytes(npy_header((10, 10), np.uint8) + bytes(7))
    with pytest.raises(ValueError, match="short.npy is truncated or damaged: its header declares .*100 bytes"):
        load_map(tmp_path / "short.npy")


def test_npz_numbers_refused_with_file_and_field(tmp_path, grid):
    cases = [
        ({"resolution_m": np.array([0.5, 0.5])}, "resolution_m must be one number, got an array "
                                                 r"of shape \(2,\)"),
        ({"resolution_m": np.array("abc")}, "resolution_m must be a number, got 'abc'"),
        ({"resolution_m": np.float64(1e-300)}, r"resolution_m must be in \[0.001, 1000\]"),
        ({"origin_m": np.array([1e308, 0.0])}, r"origin_m\[0\] must be in \[-1e\+07, 1e\+07\]"),
        ({"origin_m": np.array(["a", "b"])}, r"origin_m\[0\] must be a number, got 'a'"),
        ({"metadata": np.frombuffer(b"\xff\xfe", np.uint8)}, "metadata must be one JSON string"),
    ]
    for extra, match in cases:
        path = tmp_path / "m.npz"
        np.savez(path, cells=grid.cells, **extra)
        with pytest.raises(ValueError, match=match) as info:
            load_map(path)
        assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_save_refuses_a_resolution_no_reader_accepts(tmp_path):
    g = OccupancyGrid(np.zeros((2, 2), np.uint8), 1e-5)
    with pytest.raises(ValueError, match=r"resolution_m must be in \[0.001, 1000\]"):
        save_map(tmp_path / "m.npz", g)
    assert not (tmp_path / "m.npz").exists()


def _image_to_cells_per_pixel(img, *, negate, occupied_thresh, free_thresh, mode="trinary"):
    """The per-pixel float64 conversion that image_to_cells replaced by a look-up table."""
    maxval = 65535.0 if img.dtype == np.uint16 else 255.0
    alpha = None
    if img.ndim == 3:
        if img.shape[2] in (2, 4):
            alpha = img[..., -1].astype(np.float64) / maxval
            img = img[..., :-1]
        value = img.astype(np.float64).mean(axis=2)
    else:
        value = img.astype(np.float64)
    if mode == "raw":
        occ = value / 100.0
        unknown = value > 100
    else:
        shade = value / maxval
        occ = shade if negate else 1.0 - shade
        unknown = np.zeros(value.shape, dtype=bool)
        if mode == "scale" and alpha is not None:
            unknown = alpha <= 0.0
    cells = np.full(value.shape, UNKNOWN, dtype=np.uint8)
    cells[occ > occupied_thresh] = OCCUPIED
    cells[occ < free_thresh] = FREE
    cells[unknown] = UNKNOWN
    return np.ascontiguousarray(cells[::-1])


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("channels", [None, 1, 2, 3, 4])
def test_image_to_cells_table_matches_per_pixel_arithmetic(dtype, channels):
    from genexplore.world.mapio import image_to_cells

    rng = np.random.default_rng(channels or 0)
    shape = (37, 23) if channels is None else (37, 23, channels)
    top = np.iinfo(dtype).max
    img = rng.integers(0, top + 1, size=shape, dtype=np.int64)
    img[:3] = rng.choice([0, 100, 101, 205, 254, top], size=img[:3].shape)  # thresholds, edges
    img = img.astype(dtype)
    for mode in ("trinary", "scale", "raw"):
        for negate in (False, True):
            for occ_t, free_t in ((0.65, 0.196), (0.5, 0.5 - 1e-9), (1.0, 0.0), (0.2, 0.1)):
                kw = dict(negate=negate, occupied_thresh=occ_t, free_thresh=free_t, mode=mode)
                np.testing.assert_array_equal(image_to_cells(img, **kw),
                                              _image_to_cells_per_pixel(img, **kw), err_msg=str(kw))
