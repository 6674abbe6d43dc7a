"""core.fileio against a fault probe: paths no file can have, JSON nested too deep for the
parser (or for whatever walks the result), and ``.npz`` members whose headers would make the
reader allocate what the file cannot fill."""

from __future__ import annotations

import os
import zipfile

import numpy as np
import pytest

from genexplore.core.errors import DataError, InputError
from genexplore.core.fileio import read_bounded, read_json_file
from tests.helpers.files import npy_header, peak_bytes

#: the nesting limit of core.fileio (MAX_JSON_DEPTH), spelled out so the tests also run where
#: the name does not exist yet
LIMIT = 64


def _nested(depth: int) -> str:
    return '{"a": ' + "[" * depth + "]" * depth + "}"  # depth + 1 levels


# -- paths -------------------------------------------------------------------------------------
def test_paths_the_system_refuses_are_one_input_error_line(tmp_path):
    os.symlink(tmp_path / "b", tmp_path / "a")
    os.symlink(tmp_path / "a", tmp_path / "b")
    cases = [
        (str(tmp_path / "x\0y.json"), r"cfg '.*x\\x00y.json' is not a valid path \(it holds a NUL byte\)"),
        (tmp_path / ("n" * 300 + ".json"), r"cfg .*nnn.json cannot be opened \(File name too long\)"),
        (tmp_path / "a", r"cfg .*/a cannot be opened \(Too many levels of symbolic links\)"),
    ]
    for path, match in cases:
        for read in (read_bounded, read_json_file):
            with pytest.raises(InputError, match=match) as info:
                read(path, "cfg")
            assert "\n" not in str(info.value) and "\0" not in str(info.value)


def test_check_path_text_refuses_nul_and_over_long_names_before_any_system_call(tmp_path):
    from genexplore.core.fileio import check_path_text

    with pytest.raises(InputError, match=r"^folder '.*a\\x00b' is not a valid path \(it holds a NUL byte\)$"):
        check_path_text(str(tmp_path / "a\0b"), "folder")
    with pytest.raises(InputError, match=r"^folder .* is not a valid path \(a name longer than \d+ bytes\)$"):
        check_path_text(tmp_path / ("n" * 300) / "*.yaml", "folder")
    check_path_text(tmp_path / "maps" / "*.yaml", "folder")  # an ordinary path or glob passes
    check_path_text(tmp_path / ("*" * 300), "folder")  # a glob name is the glob's to match


# -- JSON nesting ------------------------------------------------------------------------------
@pytest.mark.parametrize("depth", [100_000, 200])
def test_json_nested_too_deep_is_one_error_line(tmp_path, depth):
    # 1e5: a RecursionError inside the parser; 200: parsed, but copy.deepcopy or a recursive
    # comparison of the result may overflow where the caller's stack is already deep
    path = tmp_path / "deep.json"
    path.write_text(_nested(depth))
    with pytest.raises(InputError, match=rf"^cfg .*deep.json is nested more than {LIMIT} levels deep$"):
        read_json_file(path, "cfg")
    with pytest.raises(DataError, match=r"^checkpoint .*deep.json is nested more than"):
        read_json_file(path, "checkpoint", error=DataError)
    from genexplore.core.fileio import parse_json

    with pytest.raises(InputError, match=r"^state is nested more than"):
        parse_json(_nested(depth), "state")


def test_json_nested_up_to_the_limit_is_read():
    from genexplore.core.fileio import MAX_JSON_DEPTH, parse_json

    assert MAX_JSON_DEPTH == LIMIT
    data = parse_json(_nested(MAX_JSON_DEPTH - 1), "state")
    depth, node = 1, data["a"]
    while node:
        depth, node = depth + 1, node[0]
    assert depth == MAX_JSON_DEPTH - 1
    with pytest.raises(InputError):
        parse_json(_nested(MAX_JSON_DEPTH), "state")
    assert parse_json('{"lr": 1e-05, "n": [1, {"k": null}]}', "state") == {"lr": 1e-05, "n": [1, {"k": None}]}


# -- .npz members ------------------------------------------------------------------------------


def test_read_npz_refuses_headers_beyond_the_member_before_allocating(tmp_path):
    from genexplore.core.fileio import read_npz

    path = tmp_path / "a.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("ok.npy", npy_header((3,), np.float64) + np.arange(3.0).tobytes())
        zf.writestr("big.npy", npy_header((5000, 5000), "V100000") + bytes(64))

    def load():
        with pytest.raises(DataError, match=r"^trial arrays .*a.npz: array big is truncated or damaged: its "
                                            r"header declares shape \(5000, 5000\) of \|V100000"):
            read_npz(path, "trial arrays", error=DataError)

    assert peak_bytes(load) < 20_000_000
    arrays, found = read_npz(path, "trial arrays", ("ok",))
    assert found == ["ok", "big"] and list(arrays) == ["ok"]
    np.testing.assert_array_equal(arrays["ok"], [0.0, 1.0, 2.0])


def test_read_npz_refuses_a_member_claiming_more_than_deflate_can_expand(tmp_path):
    from genexplore.core.fileio import read_npz

    # a float64 header of 400 MB with the zip's size field raised to match: np.load would
    # allocate it all before finding the data short
    path = tmp_path / "a.npz"
    header = npy_header((50_000_000,), np.float64)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("x.npy", header + bytes(800))
    raw = bytearray(path.read_bytes())
    at = raw.rfind(b"PK\x01\x02")
    raw[at + 24: at + 28] = (len(header) + 400_000_000).to_bytes(4, "little")
    path.write_bytes(bytes(raw))

    def load():
        with pytest.raises(InputError, match=r"^arrays .*a.npz: array x claims \d+ bytes from \d+ stored \(damaged\)$"):
            read_npz(path, "arrays")

    assert peak_bytes(load) < 20_000_000


def test_read_npz_refuses_object_arrays_and_junk(tmp_path):
    from genexplore.core.fileio import read_npz

    with zipfile.ZipFile(tmp_path / "o.npz", "w") as zf:
        zf.writestr("x.npy", npy_header((2,), object) + bytes(16))
    with pytest.raises(InputError, match=r"o.npz: array x holds Python objects"):
        read_npz(tmp_path / "o.npz", "arrays")
    (tmp_path / "j.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match=r"^arrays .*j.npz is not a readable .npz archive"):
        read_npz(tmp_path / "j.npz", "arrays")
