"""The results figure and the team-size figure, on hand-built trial logs."""

from __future__ import annotations

import numpy as np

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
