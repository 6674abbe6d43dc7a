"""``genexplore predictor``: train / evaluate / list end to end, and one-line errors."""


import pytest

from genexplore.cli import main
from tests.helpers.predictors import TINY_LAMA, install_fake_plugins, write_tiny_store


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return write_tiny_store(tmp_path_factory.mktemp("cli") / "tiny.zarr")


def _opts():
    return [x for k, v in TINY_LAMA.items() for x in ("--model-option", f"{k}={v}")]


def test_train_evaluate_list(store, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["predictor", "train", "--model", "lama", "--data", str(store), "--out", str(out),
            "--steps", "2", "--batch-size", "4", "--threads", "1", "--no-progress",
            "--checkpoint-every", "1", *_opts()]
    assert main(argv) == 0
    assert (out / "final" / "model.safetensors").is_file()
    assert "after 2 steps" in capsys.readouterr().out
    # resume with more steps continues from step 2
    assert main([*argv[:9], "3", *argv[10:]]) == 0
    assert "after 3 steps" in capsys.readouterr().out
    ev = tmp_path / "eval"
    assert main(["predictor", "evaluate", "--data", str(store), "--models",
                 f"prior,{out / 'final'}", "--out", str(ev), "--max-per-level", "2",
                 "--threads", "1", "--no-progress", "--no-fid"]) == 0
    assert (ev / "results.md").is_file() and (ev / "comparison.png").is_file()
    assert "Accuracy, unknown cells" in capsys.readouterr().out
    # --no-fid skips the Inception pass: the FID column says so instead of a number
    assert "not computed" in (ev / "results.csv").read_text()
    assert "iou_sample" in (ev / "results.csv").read_text().splitlines()[0]
    assert main(["predictor", "export", "--run", str(out), "--out", str(tmp_path / "exp")]) == 0
    card = (tmp_path / "exp" / "MODEL_CARD.md").read_text()
    assert "steps: 3" in card and (tmp_path / "exp" / "model.safetensors").is_file()
    assert main(["predictor", "export", "--run", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    capsys.readouterr()
    assert main(["predictor", "list"]) == 0
    listing = capsys.readouterr().out
    assert "prior" in listing and "no weights needed" in listing and "lama" in listing


@pytest.mark.parametrize("argv, message", [
    (["predictor", "train", "--model", "nope", "--data", "X", "--out", "Y"], "unknown predictor 'nope'"),
    (["predictor", "train", "--model", "lama", "--data", "/no/store.zarr", "--out", "Y"], "does not exist"),
    (["predictor", "evaluate", "--data", "STORE", "--models", "nope", "--out", "Y"], "unknown predictor"),
    (["predictor", "evaluate", "--data", "STORE", "--models", "/no/ckpt", "--out", "Y"], "neither"),
    (["predictor", "evaluate", "--data", "/no/store.zarr", "--models", "prior", "--out", "Y"], "does not exist"),
    (["predictor", "evaluate", "--data", "STORE", "--models", "lama", "--out", "Y", "--levels", "a,b"], "--levels"),
    (["predictor", "evaluate", "--data", "STORE", "--models", "prior", "--out", "Y", "--fid-of", "first"],
     "fid_of must be one of mean, sample"),
    (["predictor", "train", "--model", "lama", "--data", "STORE", "--out", "Y", "--model-option", "bad"], "KEY=VALUE"),
    (["predictor", "train", "--model", "lama", "--data", "STORE", "--out", "Y", "--steps", "0"], "steps"),
])
def test_bad_input_one_line_exit_2(store, tmp_path, capsys, argv, message):
    argv = [str(store) if a == "STORE" else str(tmp_path / a) if a == "Y" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_checkpoint_of_another_model(store, tmp_path, capsys):
    from genexplore.predictors import make_predictor

    make_predictor("prior", resolution=32).save_pretrained(tmp_path / "prior_ckpt")
    # initialising a lama run from a prior checkpoint is refused
    assert main(["predictor", "train", "--model", "lama", "--data", str(store), "--out",
                 str(tmp_path / "r"), "--steps", "1", "--no-progress", "--init-from",
                 str(tmp_path / "prior_ckpt"), *_opts()]) == 2
    assert "holds a 'prior' predictor, not 'lama'" in capsys.readouterr().err


def test_list_shows_installed_plugins(monkeypatch, capsys):
    install_fake_plugins(monkeypatch)
    assert main(["predictor", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(line.startswith("myprior") and "no weights needed" in line for line in lines)
    assert not any(line.startswith("default") for line in lines)


def test_train_help_states_the_true_defaults():
    import dataclasses

    from genexplore.predictors.registry import make_predictor, predictor_class
    from genexplore.predictors.train import TrainConfig
    from tests.helpers.cli import option_help
    from tests.helpers.predictors import TINY_FAMILIES

    helps = option_help("predictor", "train")
    for name in ("lama", "repaint", "ldm", "sd"):
        config = predictor_class(name).config_class
        resolution = {f.name: f.default for f in dataclasses.fields(config)}["resolution"]
        assert f"{name} {resolution}" in helps["--resolution"]
    assert "Model input size ." not in helps["--resolution"]
    assert TrainConfig().threads is None and "default: torch's own" in helps["--threads"]
    assert TrainConfig().stage is None and "default: its first" in helps["--stage"]
    # the stages named are those a built ldm model trains in (help asks the class)
    ldm = make_predictor("ldm", **TINY_FAMILIES["ldm"])
    assert f"ldm: {' then '.join(ldm.training_stages())}," in helps["--stage"]
