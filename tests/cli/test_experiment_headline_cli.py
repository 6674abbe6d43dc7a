"""``genexplore experiment`` ends with the threshold table's headline (the experiment itself is
a stand-in here: every trial folder gets one saved tiny trial)."""

from __future__ import annotations

from genexplore.cli import main
from tests.helpers.missions import stand_in_experiment, tiny_trial


def test_experiment_prints_the_headline_last(tmp_path, capsys, monkeypatch):
    from genexplore.experiment.tables import headline_lines

    log = tiny_trial()
    stand_in_experiment(monkeypatch, log.save(tmp_path / "trial"))
    out = tmp_path / "exp"
    code = main(["experiment", "--rewards", "constant,generative", "--trials", "2", "--predictor", "prior",
                 "--out", str(out), "--no-progress"])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    expected = headline_lines({"constant": [log, log], "generative": [log, log]})
    assert stdout.splitlines()[-len(expected):] == expected
    assert [line.split()[0] for line in expected[2:4]] == ["constant", "generative"]
