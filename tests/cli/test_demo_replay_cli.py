"""``genexplore demo`` step 3 also writes the replay page of its animated trial (a trial put
in place of the experiment's, so no experiment runs)."""

from __future__ import annotations

from tests.helpers.missions import stand_in_experiment, tiny_trial


def test_demo_experiment_writes_replay_page(tmp_path, capsys, monkeypatch):
    from genexplore.cli.demo_cmd import _experiment
    from genexplore.experiment.config import ExperimentConfig
    from genexplore.mission import MissionConfig
    from genexplore.world.town import TownConfig

    config = ExperimentConfig(rewards=("constant",), trials=1,
                              mission=MissionConfig(predictor="prior", time_cap_s=5.0),
                              town=TownConfig(size_m=(30.0, 30.0)))
    # its one trial is a tiny one with animation frames (the experiment is tested elsewhere)
    stand_in_experiment(monkeypatch, tiny_trial().save(tmp_path / "trial"))
    outputs = _experiment(tmp_path / "experiment", config, workers=1)
    page = tmp_path / "experiment" / "replay.html"
    assert page in outputs and page.is_file()
    assert f"replay page: {page}" in capsys.readouterr().out
    text = page.read_text()
    assert "DecompressionStream" in text and '"map_time_s":[0.0,' in text  # frames, not snapshots only
