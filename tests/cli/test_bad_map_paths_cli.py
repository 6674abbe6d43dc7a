"""``genexplore experiment --maps`` and ``genexplore explore --map`` on map files from a fault
probe: each is refused with one ``error:`` line and exit code 2, before any trial runs."""

from __future__ import annotations

import io

import numpy as np

from genexplore.cli import main

YAML_KEYS = "resolution: 0.5\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
FAST = ("--predictor", "prior", "--time-cap-s", "5", "--workers", "1", "--no-progress")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def test_experiment_maps_folder_with_a_nul_byte_image_path_is_one_line(tmp_path, capsys):
    folder = tmp_path / "maps"
    folder.mkdir()
    (folder / "m.yaml").write_text('image: "a\\0b.pgm"\n' + YAML_KEYS)
    code, _, err = run(capsys, "experiment", "--maps", folder, "--rewards", "constant", *FAST,
                       "--out", tmp_path / "out")
    assert code == 2
    line = one_error_line(err)
    assert "m.yaml" in line and "NUL byte" in line and "\0" not in line
    assert not (tmp_path / "out" / "trials").exists()


def test_experiment_maps_name_longer_than_name_max_is_one_line(tmp_path, capsys):
    code, _, err = run(capsys, "experiment", "--maps", tmp_path / ("m" * 300) / "*.yaml", "--rewards", "constant",
                       *FAST, "--out", tmp_path / "out")
    assert code == 2
    assert "is not a valid path (a name longer than" in one_error_line(err)


def test_explore_a_wide_dtype_npy_map_is_one_line(tmp_path, capsys):
    path = tmp_path / "wide.npy"
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|V100000", "fortran_order": False, "shape": (5000, 5000)})
    path.write_bytes(buf.getvalue() + bytes(64))  # a MemoryError traceback once
    code, _, err = run(capsys, "explore", "--map", path, "--out", tmp_path / "out", "--no-progress")
    assert code == 2
    assert "wide.npy: cells must have dtype uint8" in one_error_line(err)
