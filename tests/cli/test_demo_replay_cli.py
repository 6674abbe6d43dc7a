"""``genexplore demo`` step 3 also writes the replay page of its animated trial."""

from __future__ import annotations

import pytest


@pytest.mark.slow
def test_demo_experiment_writes_replay_page(tmp_path, capsys):
    from genexplore.cli.demo_cmd import _experiment
    from genexplore.experiment.config import ExperimentConfig
    from genexplore.mission import MissionConfig
    from genexplore.world.town import TownConfig

    config = ExperimentConfig(rewards=("constant",), trials=1,
                              mission=MissionConfig(predictor="prior", time_cap_s=5.0),
                              town=TownConfig(size_m=(30.0, 30.0)))
    outputs = _experiment(tmp_path / "experiment", config, workers=1)
    page = tmp_path / "experiment" / "replay.html"
    assert page in outputs and page.is_file()
    assert f"replay page: {page}" in capsys.readouterr().out
    text = page.read_text()
    assert "DecompressionStream" in text and '"map_time_s":[0.0,' in text  # frames, not snapshots only
