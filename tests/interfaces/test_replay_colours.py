"""The replay page's error colours: the predicted-map layer shows a cell predicted free that is
truly occupied ("wrongly free") in green and a cell predicted occupied that is truly free
("wrongly occupied") in blue, as the README, docs/predictors.md and
:func:`genexplore.world.viz.prediction_error_image` (the paper's Figure 3) do; the legend
names each colour by what it means."""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest

from genexplore.interfaces.replay import replay_data, write_replay
from genexplore.world import viz
from genexplore.world.grid import FREE, OCCUPIED
from tests.helpers.missions import tiny_trial


@pytest.fixture(scope="module")
def crafted():
    """The tiny trial with its first snapshot's prediction (and the step's prediction the log
    keeps for that time) replaced: right everywhere but at one occupied cell predicted free
    (0.2) and one free cell predicted occupied (0.9)."""
    from genexplore.mission.log import quantise_prediction

    log = copy.copy(tiny_trial())
    truth = np.asarray(log.truth)
    pred = np.where(truth == OCCUPIED, 0.8, 0.1)
    wrong_free = tuple(int(v) for v in np.argwhere(truth == OCCUPIED)[0])
    wrong_occ = tuple(int(v) for v in np.argwhere(truth == FREE)[-1])
    pred[wrong_free], pred[wrong_occ] = 0.2, 0.9
    first = next(iter(log.snapshots))
    log.snapshots = {**log.snapshots, first: {**log.snapshots[first], "prediction": pred}}
    maps = log.predictions["maps"].copy()
    maps[_at(log.predictions["time_s"], float(log.snapshots[first]["time_s"]))] = quantise_prediction(pred)
    log.predictions = {**log.predictions, "maps": maps}
    return log, pred, wrong_free, wrong_occ


def _at(times, t):
    """The index of the prediction shown at time ``t``: the latest at or before it."""
    return int(np.searchsorted(np.asarray(times), t + 1e-9)) - 1


def _page_image(header, blob, t):
    """The RGB picture the page paints at time ``t``: the error classes (stored as XOR
    differences, undone as the page does) through the palette."""
    e = header["index"]["errors"]
    classes = np.frombuffer(blob, np.uint8)[e["offset"]:e["offset"] + e["length"]].reshape(e["shape"])
    classes = np.bitwise_xor.accumulate(classes, axis=0)[_at(header["prediction_time_s"], t)]
    return np.asarray(header["palettes"]["error"], dtype=np.uint8)[classes]


def test_wrongly_free_is_green_and_wrongly_occupied_is_blue(crafted):
    log, pred, wrong_free, wrong_occ = crafted
    header, blob = replay_data(log)
    img = _page_image(header, blob, float(next(iter(log.snapshots.values()))["time_s"]))
    r, g, b = (int(v) for v in img[wrong_free])
    assert (r, g, b) == viz.WRONG_FREE_RGB and g > max(r, b)  # green
    r, g, b = (int(v) for v in img[wrong_occ])
    assert (r, g, b) == viz.WRONG_OCCUPIED_RGB and b > max(r, g)  # blue
    truth = np.asarray(log.truth)
    right = np.ones(truth.shape, bool)
    right[wrong_free] = right[wrong_occ] = False
    assert np.all(img[right & (truth == FREE)] == viz.CORRECT_FREE_RGB)  # white
    assert np.all(img[right & (truth == OCCUPIED)] == viz.CORRECT_OCCUPIED_RGB)  # black


def test_every_snapshot_is_painted_as_the_figures_paint_it(crafted):
    log, *_ = crafted
    header, blob = replay_data(log)
    for snap in log.snapshots.values():
        want = viz.prediction_error_image(np.asarray(snap["prediction"]) >= 0.5, log.truth)
        np.testing.assert_array_equal(_page_image(header, blob, float(snap["time_s"])), want)


def test_the_legend_names_each_error_colour(crafted, tmp_path):
    log, *_ = crafted
    page = write_replay(log, tmp_path / "replay.html").read_text()
    palette = replay_data(log)[0]["palettes"]["error"]
    legend = dict(re.findall(r'\["(correct free|correct occupied|wrongly free|wrongly occupied)", '
                             r'P\.error\[(\d)\]\]', page))
    assert set(legend) == {"correct free", "correct occupied", "wrongly free", "wrongly occupied"}
    colour = {name: tuple(palette[int(i)]) for name, i in legend.items()}
    assert colour == {"correct free": viz.CORRECT_FREE_RGB, "correct occupied": viz.CORRECT_OCCUPIED_RGB,
                      "wrongly free": viz.WRONG_FREE_RGB, "wrongly occupied": viz.WRONG_OCCUPIED_RGB}
