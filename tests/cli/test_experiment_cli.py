"""``genexplore experiment``: a tiny end-to-end run, the listed outputs, one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from genexplore.cli import main
from genexplore.cli.experiment_cmd import parse_rewards
from tests.helpers.cli import run_cli as run

TINY = ("--trials", "1", "--predictor", "prior", "--time-cap-s", "5", "--size-m", "30",
        "--workers", "1", "--no-progress")


@pytest.mark.slow
def test_tiny_experiment_lists_its_outputs_and_resumes(tmp_path, capsys):
    out = tmp_path / "exp"
    code, stdout, err = run(capsys, "experiment", "--rewards", "constant,visible", "--out", str(out), *TINY)
    assert code == 0, err
    assert "trials: 2 run, 0 already finished" in stdout
    for name in ("results.png", "thresholds.md", "thresholds.csv", "experiment.json"):
        assert (out / name).is_file()
        assert str(out / name) in stdout
    assert (out / "trials" / "visible" / "0" / "log.json").is_file()
    code, stdout, err = run(capsys, "experiment", "--rewards", "constant,visible", "--out", str(out), *TINY)
    assert code == 0, err
    assert "trials: 0 run, 2 already finished" in stdout


def _write_experiment_json(monkeypatch, capsys, out, *argv):
    """``out/experiment.json`` exactly as ``genexplore experiment *argv`` writes it, without
    running a trial: the CLI builds its config as usual, and a stand-in for ``run_experiment``
    hands it to the experiment module's own config writer and stops there."""
    import genexplore.experiment.run as experiment

    class _Stop(Exception):
        pass

    def write_config_only(config, out_dir, **kwargs):
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        experiment._check_or_write_config(Path(out_dir), config)
        raise _Stop

    with monkeypatch.context() as m:
        m.setattr(experiment, "run_experiment", write_config_only)
        with pytest.raises(_Stop):
            main(["experiment", "--out", str(out), *argv])
    capsys.readouterr()
    assert (out / "experiment.json").is_file()


def test_other_config_into_same_out_is_one_line_error(tmp_path, capsys, monkeypatch):
    out = tmp_path / "exp"
    _write_experiment_json(monkeypatch, capsys, out, "--rewards", "constant", *TINY)
    # the real run_experiment, with another speed: refused against the stored config
    code, _, err = run(capsys, "experiment", "--rewards", "constant", "--out", str(out), *TINY,
                       "--speed-mps", "3")
    assert code == 2
    assert err.startswith("error: ") and "different config" in err and err.count("\n") == 1
    assert "speed_mps" in err
    assert not (out / "trials").exists()  # refused before any trial ran


@pytest.mark.parametrize("args,message", [
    (("--rewards", "constant,bogus"), "--rewards"),
    (("--rewards", "constant", "--predictor", "nope"), "unknown predictor 'nope'"),
    (("--rewards", "constant", "--backend", "slurm"), "backend"),
])
def test_bad_options_exit_2_before_work(tmp_path, capsys, args, message):
    out = tmp_path / "never"
    code, _, err = run(capsys, "experiment", "--out", str(out), "--trials", "1", "--size-m", "30", *args)
    assert code == 2
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_parse_rewards():
    assert parse_rewards("visible, generative") == ("visible", "generative")
    with pytest.raises(ValueError, match="constant, visible, generative"):
        parse_rewards("")


def _option_help(command: str) -> dict[str, str]:
    """Each option's help text of ``genexplore COMMAND``, as ``--help`` prints it (unwrapped)."""
    import typer

    from genexplore.cli import app

    cmd = typer.main.get_command(app).commands[command]
    return {opt: p.help for p in cmd.params for opt in p.opts if opt.startswith("--")}


def test_help_states_the_true_defaults():
    import dataclasses

    from genexplore.cli.experiment_cmd import mission_default, source_defaults
    from genexplore.experiment.config import ExperimentConfig
    from genexplore.mission import MissionConfig, apply_setting

    base = MissionConfig()
    signal = apply_setting(base, "generative").entropy.signal
    assert mission_default("signal") == signal == base.entropy.signal
    for name in ("speed_mps", "time_cap_s", "dt_s", "n_samples", "n_robots", "robot_radius_m"):
        assert mission_default(name) == getattr(base, name), name
    trials = {f.name: f.default for f in dataclasses.fields(ExperimentConfig)}["trials"]
    assert source_defaults("experiment.config", "ExperimentConfig")["trials"] == trials

    experiment, explore = _option_help("experiment"), _option_help("explore")
    for helps in (experiment, explore):
        assert helps["--entropy"].endswith(f"default {signal}.") and "stream (default)" not in helps["--entropy"]
        assert f"default {base.speed_mps:g}" in helps["--speed-mps"]
        assert f"default {base.time_cap_s:g}" in helps["--time-cap-s"]
        assert f"default {base.dt_s:g}" in helps["--dt-s"]
        assert f"default {base.n_samples}" in helps["--n-samples"]
    assert f"default {trials})" in experiment["--trials"]
    assert f"(default {base.n_robots})" in experiment["--robots"]
    assert f"else {base.n_robots})" in explore["--robots"]
    assert f"default {base.robot_radius_m:g}" in explore["--robot-radius-m"]
    assert not any("MissionConfig's" in text for text in (*experiment.values(), *explore.values()) if text)


def test_defaults_are_read_from_literals_and_named_constants(tmp_path, monkeypatch):
    import genexplore
    from genexplore.cli import experiment_cmd

    folder = tmp_path / "genexplore" / "fake"
    folder.mkdir(parents=True)
    (folder / "conf.py").write_text(
        "from dataclasses import dataclass, field\n"
        "LIMIT = 7.5\n"
        "@dataclass\n"
        "class Conf:\n"
        "    a: float = 2.0\n"
        "    b: float = LIMIT\n"
        "    c: tuple = ('x', 'y')\n"
        "    d: list = field(default_factory=list)\n"
        "    e: int = 3 * 4\n")
    monkeypatch.setattr(genexplore, "__file__", str(tmp_path / "genexplore" / "__init__.py"))
    experiment_cmd.source_defaults.cache_clear()
    try:
        got = experiment_cmd.source_defaults("fake.conf", "Conf")
        assert got == {"LIMIT": 7.5, "a": 2.0, "b": 7.5, "c": ("x", "y")}  # no default_factory, no arithmetic
        assert experiment_cmd.source_defaults("fake.missing", "Conf") == {}
    finally:
        experiment_cmd.source_defaults.cache_clear()
    assert experiment_cmd.default_text(None) == "default: MissionConfig's"
    assert experiment_cmd.default_text(400.0) == "default 400" and experiment_cmd.default_text(0.5) == "default 0.5"
