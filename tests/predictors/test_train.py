"""The generic trainer: runs, logs, checkpoints, resumes exactly, refuses mismatches."""

import csv
import json

import numpy as np
import pytest
import torch

from genexplore.predictors.base import MapPredictor
from genexplore.predictors.train import TrainConfig, train
from tests.helpers.predictors import TINY_LAMA

FAST = dict(batch_size=4, checkpoint_every=2, log_every=1, progress=False, threads=1,
            warmup_steps=0)


def _weights(folder):
    return MapPredictor.from_pretrained(folder).state_dict()


def test_train_three_steps_writes_everything(tiny_store, tmp_path):
    out = tmp_path / "run"
    res = train("lama", tiny_store, out, TrainConfig(steps=3, **FAST), model_config=TINY_LAMA)
    assert res.steps == 3 and np.isfinite(res.final_loss)
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert [int(r["step"]) for r in rows] == [1, 2, 3]
    assert {"loss", "lr", "elapsed_s", "bce", "gradient"} <= set(rows[0])
    card = json.loads((out / "final" / "config.json").read_text())
    assert card["predictor"] == "lama" and card["training"]["steps"] == 3
    assert card["training"]["data"]["snapshots"] == 36
    assert "hardware" in card["training"] and "wall_time_s" in card["training"]
    assert "steps: 3" in (out / "final" / "MODEL_CARD.md").read_text()
    assert (out / "checkpoint.safetensors").is_file() and not (out / "checkpoint.pt").exists()
    loaded = MapPredictor.from_pretrained(out / "final")
    assert loaded.predict(np.zeros((40, 40), np.uint8)).shape == (1, 40, 40)


def test_kill_and_resume_equals_straight_training(tiny_store, tmp_path):
    cfg = dict(model_config=TINY_LAMA)
    train("lama", tiny_store, tmp_path / "straight", TrainConfig(steps=4, **FAST), **cfg)
    train("lama", tiny_store, tmp_path / "resumed", TrainConfig(steps=2, **FAST), **cfg)
    train("lama", tiny_store, tmp_path / "resumed", TrainConfig(steps=4, **FAST), **cfg)
    a, b = _weights(tmp_path / "straight" / "final"), _weights(tmp_path / "resumed" / "final")
    for k in a:
        assert torch.equal(a[k], b[k]), k
    logs = [list(csv.DictReader((tmp_path / d / "log.csv").open())) for d in ("straight", "resumed")]
    assert [r["step"] for r in logs[1]] == ["1", "2", "3", "4"]
    assert [r["loss"] for r in logs[0]] == [r["loss"] for r in logs[1]]


def test_training_changes_weights_and_ema(tiny_store, tmp_path):
    from genexplore.predictors.lama import LamaConfig, LamaPredictor

    fresh = LamaPredictor(LamaConfig(**TINY_LAMA), seed=0).state_dict()
    train("lama", tiny_store, tmp_path / "r", TrainConfig(steps=2, ema_decay=0.5, **FAST),
          model_config=TINY_LAMA)
    got = _weights(tmp_path / "r" / "final")
    assert any(not torch.equal(fresh[k], got[k]) for k in fresh)


def test_ema_averages_parameters_and_copies_buffers():
    from genexplore.predictors.train import _Ema

    model = torch.nn.BatchNorm1d(2)
    ema = _Ema(model, decay=0.5)
    with torch.no_grad():
        model.weight.fill_(3.0)           # parameter: 1 -> 3
        model.running_mean.fill_(4.0)     # float buffer: 0 -> 4
    ema.update(model)
    assert torch.allclose(ema.state["weight"], torch.full((2,), 2.0))
    assert torch.equal(ema.state["running_mean"], torch.full((2,), 4.0))


def test_resume_refusals(tiny_store, tmp_path):
    out = tmp_path / "run"
    train("lama", tiny_store, out, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    with pytest.raises(FileExistsError, match="already holds a training checkpoint"):
        train("lama", tiny_store, out, TrainConfig(steps=2, **FAST), model_config=TINY_LAMA,
              resume=False)
    with pytest.raises(ValueError, match="batch_size"):
        train("lama", tiny_store, out, TrainConfig(steps=2, **{**FAST, "batch_size": 2}),
              model_config=TINY_LAMA)
    with pytest.raises(ValueError, match="model config differs"):
        train("lama", tiny_store, out, TrainConfig(steps=2, **FAST),
              model_config={**TINY_LAMA, "n_blocks": 2})


def test_bad_inputs(tiny_store, tmp_path):
    with pytest.raises(ValueError, match="no weights to train"):
        train("prior", tiny_store, tmp_path / "p", TrainConfig(steps=1, **FAST))
    with pytest.raises(ValueError, match="unknown predictor"):
        train("nope", tiny_store, tmp_path / "p", TrainConfig(steps=1, **FAST))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        train("lama", tmp_path / "missing.zarr", tmp_path / "p", TrainConfig(steps=1, **FAST))
    with pytest.raises(ValueError, match="unknown training stage"):
        train("lama", tiny_store, tmp_path / "p", TrainConfig(steps=1, stage="vae", **FAST),
              model_config=TINY_LAMA)
    with pytest.raises(ValueError, match="steps"):
        TrainConfig(steps=0)
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(lr_schedule="linear")


def test_init_from_starts_from_given_weights(tiny_store, tmp_path):
    train("lama", tiny_store, tmp_path / "a", TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    start = _weights(tmp_path / "a" / "final")
    res = train("lama", tiny_store, tmp_path / "b", TrainConfig(steps=1, seed=5, **FAST),
                model_config=TINY_LAMA, init_from=tmp_path / "a" / "final")
    card = json.loads((res.final / "config.json").read_text())
    assert card["training"]["init_from"].endswith("final")
    got = _weights(res.final)
    # one small step from the given weights stays close to them (a fresh seed-5 init would not)
    diffs = [float((got[k] - start[k]).abs().max()) for k in start if start[k].is_floating_point()]
    assert max(diffs) < 0.05


def test_lr_schedule():
    cfg = TrainConfig(steps=100, lr=1.0, warmup_steps=10, lr_schedule="cosine")
    assert cfg.lr_at(0) == pytest.approx(0.1) and cfg.lr_at(9) == pytest.approx(1.0)
    assert cfg.lr_at(99) == pytest.approx(0.1, abs=0.01)
    assert TrainConfig(lr=0.5, warmup_steps=0).lr_at(1000) == 0.5
