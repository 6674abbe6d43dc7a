"""Tests for genexplore.world.viz: map pictures, paths, prediction-error colours, atomic saves."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.world import viz
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from tests.helpers.files import PNG_SIGNATURE


def test_grid_rgb_colours():
    cells = np.array([[UNKNOWN, FREE, OCCUPIED]], np.uint8)
    rgb = viz.grid_rgb(cells)
    assert rgb.dtype == np.uint8 and rgb.shape == (1, 3, 3)
    np.testing.assert_array_equal(rgb[0], [[128, 128, 128], [255, 255, 255], [0, 0, 0]])
    with pytest.raises(ValueError, match="dtype"):
        viz.grid_rgb(np.zeros((2, 2), np.int64))


def test_draw_grid_in_metres_origin_lower_and_paths(tmp_path):
    cells = np.full((40, 60), FREE, np.uint8)
    cells[-5:] = OCCUPIED  # top rows of the map
    grid = OccupancyGrid(cells, 0.5, (10.0, -5.0))
    fig, ax = viz.new_figure()
    viz.draw_grid(ax, grid, title="t")
    im = ax.get_images()[0]
    assert im.origin == "lower"
    assert tuple(im.get_extent()) == (10.0, 40.0, -5.0, 15.0)
    paths = [np.array([[12.0, 0.0], [20.0, 5.0]]), np.array([[30.0, 1.0], [35.0, 2.0], [36, 3]])]
    viz.draw_paths(ax, paths, grid)
    lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("robot")]
    assert len(lines) == 2 and lines[0].get_color() != lines[1].get_color()
    np.testing.assert_allclose(lines[1].get_xydata(), paths[1])
    assert ax.get_xlim() == (10.0, 40.0)
    arr = viz.figure_to_rgb(fig)
    assert arr.dtype == np.uint8 and arr.ndim == 3
    with pytest.raises(ValueError, match=r"\[T, 2\]"):
        viz.draw_paths(ax, [np.zeros((3, 3))], grid)
    out = viz.save_figure(fig, tmp_path / "sub" / "m.png")
    assert out.read_bytes().startswith(PNG_SIGNATURE)


def test_draw_grid_orientation_in_pixels():
    cells = np.full((20, 20), FREE, np.uint8)
    cells[-4:] = OCCUPIED  # north
    fig, ax = viz.new_figure(size_in=(2, 2))
    viz.draw_grid(ax, cells, axis_labels=False)
    ax.set_axis_off()
    arr = viz.figure_to_rgb(fig).astype(float).mean(axis=2)
    h = arr.shape[0]
    assert arr[int(0.2 * h)].min() < 50  # dark band near the top of the picture
    assert arr[int(0.8 * h)].min() > 200


def test_prediction_error_colours():
    truth = np.array([[FREE, FREE, OCCUPIED, OCCUPIED, UNKNOWN]], np.uint8)
    pred = np.array([[False, True, True, False, True]])
    rgb = viz.prediction_error_image(pred, truth)
    np.testing.assert_array_equal(
        rgb[0], [viz.CORRECT_FREE_RGB, viz.WRONG_OCCUPIED_RGB, viz.CORRECT_OCCUPIED_RGB,
                 viz.WRONG_FREE_RGB, viz.UNKNOWN_TRUTH_RGB])
    assert viz.WRONG_FREE_RGB[1] > 100 and viz.WRONG_FREE_RGB[2] == 0  # green
    assert viz.WRONG_OCCUPIED_RGB[2] == 255 and viz.WRONG_OCCUPIED_RGB[1] == 0  # blue
    np.testing.assert_array_equal(viz.prediction_error_image(pred.astype(np.uint8),
                                                             OccupancyGrid(truth)), rgb)
    with pytest.raises(ValueError, match="shape"):
        viz.prediction_error_image(pred[:, :2], truth)
    with pytest.raises(ValueError, match="0/1"):
        viz.prediction_error_image(np.full(truth.shape, 2), truth)


def test_save_figure_refuses_and_leaves_nothing(tmp_path):
    fig, _ = viz.new_figure()
    with pytest.raises(ValueError, match="suffix"):
        viz.save_figure(fig, tmp_path / "noext")
    with pytest.raises(ValueError, match="unknown format 'xyz'"):
        viz.save_figure(fig, tmp_path / "a.xyz")
    assert list(tmp_path.iterdir()) == []


def test_save_gif(tmp_path):
    import imageio.v3 as iio

    frames = [np.full((8, 10, 3), v, np.uint8) for v in (0, 120, 255)]
    path = viz.save_gif(frames, tmp_path / "a.gif", fps=4)
    back = iio.imread(path, index=None)
    assert back.shape[0] == 3 and back.shape[1:3] == (8, 10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]
    for bad, match in [([], "at least one"), ([frames[0], frames[0][:4]], "frame 1"),
                       ([frames[0].astype(float)], "uint8")]:
        with pytest.raises(ValueError, match=match):
            viz.save_gif(bad, tmp_path / "b.gif")
    with pytest.raises(ValueError, match="fps"):
        viz.save_gif(frames, tmp_path / "b.gif", fps=0)
    with pytest.raises(ValueError, match=".gif"):
        viz.save_gif(frames, tmp_path / "b.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]


def test_reliability_figure(tmp_path):
    import numpy as np

    from genexplore.uncertainty.scores import calibration
    from genexplore.world.viz import reliability_figure

    rng = np.random.default_rng(0)
    p = rng.random(500)
    c = calibration(p, rng.random(500) < p, np.ones(500, bool))
    out = reliability_figure({"lama": c}, tmp_path / "rel.png", title="unknown cells")
    assert out.is_file() and out.stat().st_size > 1000
