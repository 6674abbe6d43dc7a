"""The results figure and the team-size figure, on hand-built trial logs."""

from __future__ import annotations

import numpy as np
import pytest

from genexplore.experiment import figures as figs
from genexplore.experiment.style import reward_colours, reward_label
from tests.helpers.trial_logs import accuracy_log, explored_log


def test_results_figure_shows_every_reward(tmp_path):
    names = ["constant", "visible", "generative", "generative-paper", "extra"]
    logs = {name: [accuracy_log(i, 100.0 + 20 * k + i, slope=1 + k) for i in range(2)] for k, name in enumerate(names)}
    fig = figs.build_results_figure(logs)
    top, bottom = fig.axes[:2]
    colours = reward_colours(names)
    assert len(set(colours.values())) == 5
    from matplotlib.colors import to_hex

    legend = [t.get_text() for t in top.get_legend().get_texts()]
    assert legend == [f"{reward_label(n)} (n=2)" for n in names]
    for ax, per_reward in ((top, 1), (bottom, 2)):  # bottom: solid + dotted (all cells) per reward
        drawn = [to_hex(line.get_color()) for line in ax.get_lines() if line.get_linestyle() != "--"]
        assert sorted(drawn) == sorted(to_hex(colours[n]) for n in names for _ in range(per_reward))
        assert len(ax.collections) == 5  # one IQR band each
    assert figs.results_figure(logs, tmp_path / "results.png").stat().st_size > 0


def test_team_size_figure(tmp_path):
    logs = {1: {"visible": [explored_log(0, 50.0), explored_log(1, 70.0), explored_log(2, np.nan)]},
            3: {"visible": [explored_log(0, 20.0), explored_log(1, 25.0), explored_log(2, 30.0)]}}
    path = figs.team_size_figure(logs, tmp_path / "t.png")
    assert path.is_file() and path.stat().st_size > 1000


def test_spread_positions_keeps_labels_apart_and_near_their_lines():
    ys = np.array([100.0, 98.0, 90.0, 99.6])
    out = figs.spread_positions(ys, 3.0)
    assert list(np.argsort(out)) == list(np.argsort(ys))  # the order is kept
    assert np.diff(np.sort(out)).min() >= 3.0 - 1e-9
    assert out[2] == 90.0  # a label with room stays on its line
    block = [0, 1, 3]  # the three that crowd are centred on their lines' mean
    assert np.mean(out[block]) == np.mean(ys[block])
    assert list(figs.spread_positions([1.0, 10.0], 3.0)) == [1.0, 10.0]


def test_results_figure_threshold_labels_do_not_overlap():
    from genexplore.experiment.tables import OBSERVED, PREDICTED

    logs = {"visible": [accuracy_log(i, 100.0 + 10 * i) for i in range(2)]}
    fig = figs.build_results_figure(logs)
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    for ax, thresholds in zip(fig.axes[:2], (OBSERVED[2], PREDICTED[2])):
        labels = [t for t in ax.texts if t.get_text().endswith(" %")]
        assert sorted(t.get_text() for t in labels) == sorted(f"{100 * th:g} %" for th in thresholds)
        boxes = [t.get_window_extent(renderer) for t in labels]
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                assert not a.overlaps(b), (a, b)
        # each label is still beside its line: within two lines of text of it
        for t in labels:
            line_y = ax.transData.transform((0.0, t.xy[1]))[1]
            assert abs(t.get_window_extent(renderer).y0 + t.get_window_extent(renderer).height / 2 - line_y) \
                < 2 * figs.THRESHOLD_LABEL_GAP_PT * fig.dpi / 72


@pytest.fixture(scope="module")
def trial():
    from tests.helpers.missions import tiny_trial

    return tiny_trial()


def _tiled(log, reps):
    import copy

    log = copy.deepcopy(log)
    for snap in log.snapshots.values():
        for key in ("cells", "entropy"):
            snap[key] = np.tile(np.asarray(snap[key]), reps)
    return log


def test_entropy_figure_has_a_colour_bar_metre_axes_and_the_map_aspect(tmp_path, trial):
    log = trial
    fig = figs.build_entropy_figure(log)
    n = len(log.snapshots)
    maps = fig.axes[: 2 * n]
    bars = [bar for ax in fig.axes for bar in ax.child_axes if bar.get_ylabel() == "bits"]
    assert len(bars) == 1 and bars[0].get_ylim() == (0.0, 1.0)
    assert maps[n].get_xlabel() == "x [m]" and maps[0].get_ylabel() == "y [m]" == maps[n].get_ylabel()
    h_m, w_m = np.asarray(log.truth).shape[0] * log.resolution_m, np.asarray(log.truth).shape[1] * log.resolution_m
    assert maps[n].get_xlim() == (0.0, w_m) and maps[n].get_ylim() == (0.0, h_m)  # ticks in metres
    square = fig.get_size_inches()
    # a map four times as wide as high gives a wide, low figure, not square panels half blank
    wide = figs.build_entropy_figure(_tiled(log, (1, 4))).get_size_inches()
    assert wide[0] / wide[1] > 2.5 * square[0] / square[1]
    fig.draw_without_rendering()
    panel = maps[0].get_window_extent()
    assert abs(panel.width / panel.height - 1.0) < 0.02  # the square town fills its panel
    assert figs.entropy_figure(log, tmp_path / "e.png").stat().st_size > 0


def test_animation_frames_show_robots_as_discs_and_the_time():
    from genexplore.world.viz import robot_colours

    cells = np.ones((100, 100), dtype=np.uint8)  # all free: white
    entropy = np.zeros_like(cells)
    positions = np.array([[10.0, 10.0], [40.0, 30.0]])
    frame = figs.frame_rgb(cells, entropy, positions, 0.5, (0.0, 0.0), scale=4)
    radius = max(figs.MIN_ROBOT_RADIUS_PX, round(figs.ROBOT_RADIUS_SHARE * 400))
    for colour in robot_colours(2):
        rgb = (np.array(colour[:3]) * 255).astype(np.uint8)
        n = int(np.all(frame == rgb, axis=-1).sum())
        inner = radius - max(1, radius // 4)
        assert 0.7 * np.pi * inner ** 2 < n < 1.3 * np.pi * inner ** 2, n  # a disc, not a dot
    # the robot at (10 m, 10 m) is at pixel row 400 - 80, column 80 (row 0 at the top)
    assert not np.all(frame[320, 80] == 255)
    timed = figs.frame_rgb(cells, entropy, positions, 0.5, (0.0, 0.0), scale=4, time_s=12.5)
    later = figs.frame_rgb(cells, entropy, positions, 0.5, (0.0, 0.0), scale=4, time_s=99.0)
    corner = (slice(0, 40), slice(0, 120))
    assert np.all(frame[corner] == 255) and not np.all(timed[corner] == 255)
    assert not np.array_equal(timed[corner], later[corner])  # the label follows the time
    assert np.array_equal(timed[60:], frame[60:])  # and covers nothing else


def test_animation_of_a_small_map_is_enlarged(tmp_path, trial):
    from PIL import Image

    log = trial  # 60 x 60 cells
    assert figs.frame_scale(60) == (1, 7) and figs.frame_scale(200) == (1, 2) and figs.frame_scale(2100)[1] == 1
    with Image.open(figs.animation(log, tmp_path / "a.gif")) as img:
        assert img.size == (420, 420) and img.n_frames == len(log.frames["cells"])
