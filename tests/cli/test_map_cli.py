"""``genexplore map``: generate / convert / show, exit codes and one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from genexplore.cli.map_cmd import parse_size_m
from genexplore.world.floorplan import FloorPlanConfig, floorplan_from_seed
from genexplore.world.mapio import load_map, load_map_bundle
from genexplore.world.town import TownConfig, town_from_seed
from tests.helpers.cli import one_line_error
from tests.helpers.cli import run_cli as run
from tests.helpers.files import PNG_SIGNATURE, npy_header, pgm_bytes, png_header


def test_generate_writes_map_server_files(tmp_path, capsys):
    out = tmp_path / "maps" / "town.yaml"
    code, stdout, err = run(capsys, "map", "generate", "--seed", "4", "--out", str(out))
    assert code == 0, err
    assert str(out) in stdout and "town-v1" in stdout
    bundle = load_map_bundle(out)
    town = town_from_seed(4)
    assert bundle.grid == town.grid
    np.testing.assert_array_equal(bundle.labels, town.labels)
    assert bundle.metadata["seed"] == 4 and bundle.metadata["version"] == "town-v1"
    assert (tmp_path / "maps" / "town.pgm").is_file()
    assert yaml.safe_load(out.read_text())["image"] == "town.pgm"


def test_generate_size_resolution_and_formats(tmp_path, capsys):
    code, _, err = run(capsys, "map", "generate", "--seed", "1", "--out", str(tmp_path / "a.npz"),
                       "--size-m", "40x30", "--resolution-m", "0.25")
    assert code == 0, err
    bundle = load_map_bundle(tmp_path / "a.npz")
    assert bundle.grid.shape == (120, 160) and bundle.grid.resolution_m == 0.25
    assert bundle.grid == town_from_seed(1, TownConfig(size_m=(40.0, 30.0), resolution_m=0.25)).grid
    code, _, err = run(capsys, "map", "generate", "--seed", "1", "--out", str(tmp_path / "b.yaml"),
                       "--size-m", "20", "--image-format", "png")
    assert code == 0, err
    assert (tmp_path / "b.png").is_file() and load_map(tmp_path / "b.yaml").shape == (40, 40)
    code, _, err = run(capsys, "map", "generate", "--seed", "1", "--out", str(tmp_path / "c.npy"),
                       "--size-m", "20")
    assert code == 0, err
    assert load_map(tmp_path / "c.npy").shape == (40, 40)


def test_generate_floorplan_writes_map_server_files(tmp_path, capsys):
    out = tmp_path / "plan.yaml"
    code, stdout, err = run(capsys, "map", "generate", "--kind", "floorplan", "--seed", "3", "--out", str(out))
    assert code == 0, err
    assert str(out) in stdout and "floorplan-v1" in stdout and "doors" in stdout
    bundle = load_map_bundle(out)
    plan = floorplan_from_seed(3)
    assert bundle.grid == plan.grid and bundle.grid.resolution_m == 0.1
    np.testing.assert_array_equal(bundle.labels, plan.labels)
    assert bundle.metadata == plan.metadata() and bundle.metadata["generator"] == "genexplore.floorplan"
    assert (tmp_path / "plan.pgm").is_file()
    assert yaml.safe_load(out.read_text())["image"] == "plan.pgm"


def test_generate_floorplan_size_and_resolution(tmp_path, capsys):
    code, _, err = run(capsys, "map", "generate", "--kind", "floorplan", "--seed", "1", "--out",
                       str(tmp_path / "p.npz"), "--size-m", "30x20", "--resolution-m", "0.2")
    assert code == 0, err
    bundle = load_map_bundle(tmp_path / "p.npz")
    assert bundle.grid.shape == (100, 150) and bundle.grid.resolution_m == 0.2
    cfg = FloorPlanConfig(width_m=(30.0, 30.0), height_m=(20.0, 20.0), resolution_m=0.2)
    assert bundle.grid == floorplan_from_seed(1, cfg).grid
    code, _, err = run(capsys, "map", "generate", "--kind", "floorplan", "--seed", "1", "--out",
                       str(tmp_path / "q.yaml"), "--size-m", "3")
    assert code == 2 and "width_m min 3.0 must hold one room" in one_line_error(err)
    code, _, err = run(capsys, "map", "generate", "--kind", "house", "--seed", "1", "--out", str(tmp_path / "r.yaml"))
    line = one_line_error(err)
    assert code == 2 and "--kind" in line and "town, floorplan" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.npz"]


def test_generate_help_names_the_kinds(capsys):
    code, out, _ = run(capsys, "map", "generate", "--help")
    assert code == 0 and "--kind" in out and "floorplan" in out


def test_convert_and_show(tmp_path, capsys):
    src = tmp_path / "t.yaml"
    assert run(capsys, "map", "generate", "--seed", "2", "--out", str(src), "--size-m", "30")[0] == 0
    code, _, err = run(capsys, "map", "convert", str(src), "--out", str(tmp_path / "t.npz"))
    assert code == 0, err
    a, b = load_map_bundle(src), load_map_bundle(tmp_path / "t.npz")
    assert a.grid == b.grid and a.metadata == b.metadata
    np.testing.assert_array_equal(a.labels, b.labels)
    png = tmp_path / "pics" / "t.png"
    code, stdout, err = run(capsys, "map", "show", str(src), "--out", str(png))
    assert code == 0, err
    assert str(png) in stdout and png.read_bytes().startswith(PNG_SIGNATURE)


@pytest.mark.slow
def test_show_with_rollout(tmp_path, capsys):
    src = tmp_path / "t.npz"
    assert run(capsys, "map", "generate", "--seed", "2", "--out", str(src), "--size-m", "30")[0] == 0
    png = tmp_path / "r.png"
    code, stdout, err = run(capsys, "map", "show", str(src), "--out", str(png),
                            "--rollout-seed", "0", "--coverage", "0.3")
    assert code == 0, err
    assert "coverage" in stdout and png.stat().st_size > 1000


def test_bad_map_file_exit_2_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: x.pgm\nresolution: -1\norigin: [0, 0, 0]\nnegate: 0\n"
                   "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    code, _, err = run(capsys, "map", "show", str(bad), "--out", str(tmp_path / "x.png"))
    assert code == 2
    line = one_line_error(err)
    assert str(bad) in line and "resolution" in line
    assert not (tmp_path / "x.png").exists()
    code, _, err = run(capsys, "map", "show", str(tmp_path / "missing.yaml"), "--out",
                       str(tmp_path / "x.png"))
    assert code == 2 and "not found" in one_line_error(err)
    code, _, err = run(capsys, "map", "convert", str(bad), "--out", str(tmp_path / "y.npz"))
    assert code == 2 and not (tmp_path / "y.npz").exists()


def test_bad_options_exit_2(tmp_path, capsys):
    out = str(tmp_path / "t.yaml")
    for argv, needle in [
        (["--size-m", "abc"], "--size-m"),
        (["--resolution-m", "0"], "resolution_m"),
        (["--size-m", "10.3"], "whole number"),
        (["--image-format", "jpg"], "image_format"),
    ]:
        code, _, err = run(capsys, "map", "generate", "--seed", "1", "--out", out, *argv)
        assert code == 2, argv
        assert needle in one_line_error(err)
    code, _, err = run(capsys, "map", "generate", "--seed", "1", "--out", str(tmp_path / "t.txt"))
    assert code == 2 and "extension" in one_line_error(err)
    assert list(tmp_path.iterdir()) == []


def test_usage_errors_exit_2(tmp_path, capsys):
    code, _, err = run(capsys, "map", "generate", "--out", str(tmp_path / "t.yaml"))  # no --seed
    assert code == 2 and "--seed" in err


@pytest.mark.parametrize("cmd", [[], ["generate"], ["convert"], ["show"]])
def test_help(capsys, cmd):
    code, out, _ = run(capsys, "map", *cmd, "--help")
    assert code == 0 and "Usage" in out


def test_parse_size_m():
    assert parse_size_m("100") == (100.0, 100.0)
    assert parse_size_m("120x80") == (120.0, 80.0)
    for bad in ("", "0", "-5", "1x2x3", "inf", "ax3"):
        with pytest.raises(ValueError, match="--size-m"):
            parse_size_m(bad)


# --------------------------------------------------------------------------------------------
# every bad map gets one line naming the file and field, exit 2, never a traceback
# --------------------------------------------------------------------------------------------
def _map_yaml(tmp_path, **fields):
    from genexplore.world.grid import OccupancyGrid
    from genexplore.world.mapio import save_map

    path = save_map(tmp_path / "m.yaml", OccupancyGrid(np.ones((6, 8), np.uint8), 0.5))
    doc = yaml.safe_load(path.read_text())
    doc.update(fields)
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("fields,needle", [
    ({"image": "/dev/zero"}, "image /dev/zero is not a regular file"),
    ({"image": "."}, "is a folder, not a file"),
    ({"image": "/etc/passwd"}, "image /etc/passwd is not an image file"),
    ({"resolution": "abc"}, "resolution must be a number, got 'abc'"),
    ({"resolution": 1e-300}, "resolution must be in [0.001, 1000]"),
    ({"origin": [1e308, -1e308, 0]}, "origin x must be in [-1e+07, 1e+07]"),
    ({"negate": True}, "negate (0 or 1, as in ROS map_server) must be an integer"),
], ids=["dev-zero", "folder", "passwd", "abc", "tiny-res", "huge-origin", "negate-true"])
def test_bad_map_yaml_one_line(tmp_path, capsys, fields, needle):
    path = _map_yaml(tmp_path, **fields)
    code, _, err = run(capsys, "map", "convert", str(path), "--out", str(tmp_path / "o.npz"))
    assert code == 2
    line = one_line_error(err)
    assert str(path) in line and needle in line
    assert not (tmp_path / "o.npz").exists()


def test_numeric_string_resolution_converts(tmp_path, capsys):
    path = _map_yaml(tmp_path)
    path.write_text(path.read_text().replace("resolution: 0.5", "resolution: 5e-2"))
    code, _, err = run(capsys, "map", "convert", str(path), "--out", str(tmp_path / "o.npz"))
    assert code == 0, err
    assert load_map(tmp_path / "o.npz").resolution_m == 0.05


def test_memory_bombs_refused_one_line(tmp_path, capsys):
    import zipfile

    laughs = "".join(f"{k}: &{k} [{', '.join([f'*{p}'] * 9)}]\n"
                     for p, k in zip("abcdefgh", "bcdefghi"))
    (tmp_path / "laughs.yaml").write_text('a: &a ["lol", "lol"]\n' + laughs)
    (tmp_path / "m.pgm").write_bytes(pgm_bytes(1, 1, b"\xfe"))
    path = _map_yaml(tmp_path, image="big.png")
    (tmp_path / "big.png").write_bytes(png_header(12000, 12000))
    (tmp_path / "huge.npy").write_bytes(npy_header((200_000, 200_000), np.float64))
    with zipfile.ZipFile(tmp_path / "huge.npz", "w") as zf:
        zf.writestr("cells.npy", npy_header((200_000, 200_000), np.uint8))
    for src, needle in [("laughs.yaml", "YAML aliases (*a) are not allowed"),
                        (path.name, "more than the limit of 25000000 cells"),
                        ("huge.npy", "cells of 200000 x 200000 = 4e+10 cells is more than"),
                        ("huge.npz", "array cells of 200000 x 200000")]:
        code, _, err = run(capsys, "map", "convert", str(tmp_path / src), "--out",
                           str(tmp_path / "o.npz"))
        assert code == 2, src
        line = one_line_error(err)
        assert src in line and needle in line
    code, _, err = run(capsys, "map", "generate", "--seed", "1", "--out", str(tmp_path / "t.npz"),
                       "--size-m", "1000000")
    assert code == 2 and "more than the limit of 25000000 cells" in one_line_error(err)
    assert not (tmp_path / "o.npz").exists() and not (tmp_path / "t.npz").exists()


def test_npz_resolution_array_one_line(tmp_path, capsys):
    path = tmp_path / "a.npz"
    np.savez(path, cells=np.ones((4, 4), np.uint8), resolution_m=np.array([0.5, 0.5]))
    code, _, err = run(capsys, "map", "convert", str(path), "--out", str(tmp_path / "o.npy"))
    assert code == 2
    line = one_line_error(err)
    assert str(path) in line and "resolution_m must be one number" in line


def test_rollout_on_a_one_cell_map_one_line(tmp_path, capsys):
    path = tmp_path / "one.npy"
    np.save(path, np.ones((1, 1), np.uint8))
    code, _, err = run(capsys, "map", "show", str(path), "--out", str(tmp_path / "x.png"),
                       "--rollout-seed", "0")
    assert code == 2
    line = one_line_error(err)
    assert str(path) in line and "too small for a rollout" in line
    assert not (tmp_path / "x.png").exists()
