"""The trainer's checkpoint cannot run code, damage is one line, failures leave no debris."""

from __future__ import annotations

import json
import os
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from genexplore.cli import main
from genexplore.core.errors import DataError, InputError
from genexplore.predictors.train import (
    CHECKPOINT_NAME,
    LEGACY_CHECKPOINT_NAME,
    LOCK_NAME,
    TrainConfig,
    TrainingDivergedError,
    export_checkpoint,
    train,
)
from genexplore.predictors.train_state import load_state, save_state
from tests.helpers.predictors import TINY_LAMA

FAST = dict(batch_size=4, checkpoint_every=1, log_every=1, progress=False, threads=1,
            warmup_steps=0)
OPTS = [x for k, v in TINY_LAMA.items() for x in ("--model-option", f"{k}={v}")]


class _WritesMarker:
    """Unpickling this object calls ``Path.write_text(marker)``: the classic pickle exploit."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "code ran"))


def _malicious(path: Path, marker: Path) -> Path:
    with path.open("wb") as fh:
        pickle.dump({"model_name": "lama", "train_config": _WritesMarker(marker)}, fh)
    return path


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def _train_argv(store, out, *extra):
    return ["predictor", "train", "--model", "lama", "--data", str(store), "--out", str(out),
            "--batch-size", "4", "--threads", "1", "--no-progress", "--warmup-steps", "0",
            "--checkpoint-every", "1", *OPTS, *extra]


@pytest.mark.parametrize("name", [LEGACY_CHECKPOINT_NAME, CHECKPOINT_NAME])
def test_a_malicious_pickle_is_refused_and_never_run(tiny_store, tmp_path, capsys, name):
    """A crafted checkpoint whose unpickling writes a file: export and resume refuse it."""
    run = tmp_path / "run"
    run.mkdir()
    marker = tmp_path / "pwned"
    _malicious(run / name, marker)
    (run / "train_config.json").write_text(json.dumps({"data": {"path": str(tiny_store)}}))
    assert main(["predictor", "export", "--run", str(run), "--out", str(tmp_path / "exp")]) == 2
    err = _one_line_error(capsys)
    assert str(run / name) in err
    assert main(_train_argv(tiny_store, run, "--steps", "2")) == 2
    assert str(run / name) in _one_line_error(capsys)
    assert not marker.exists()
    assert not (tmp_path / "exp").exists()


def test_an_old_pickle_checkpoint_says_restart(tiny_store, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"model_name": "lama", "step": 3}, run / LEGACY_CHECKPOINT_NAME)
    with pytest.raises(DataError, match="old pickle format.*restart"):
        train("lama", tiny_store, run, TrainConfig(steps=2, **FAST), model_config=TINY_LAMA)
    with pytest.raises(DataError, match="cannot export"):
        export_checkpoint(run, tmp_path / "exp")


def test_no_torch_load_without_weights_only_in_the_source_tree():
    src = Path(__file__).resolve().parents[2] / "src"
    offenders = []
    for path in src.rglob("*.py"):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if "torch.load(" in line and "weights_only=True" not in line:
                offenders.append(f"{path.relative_to(src)}:{i}")
    assert offenders == []


def test_resume_with_ema_equals_straight_training(tiny_store, tmp_path):
    cfg = dict(model_config=TINY_LAMA)
    ema = dict(FAST, ema_decay=0.5)
    train("lama", tiny_store, tmp_path / "a", TrainConfig(steps=3, **ema), **cfg)
    train("lama", tiny_store, tmp_path / "b", TrainConfig(steps=1, **ema), **cfg)
    train("lama", tiny_store, tmp_path / "b", TrainConfig(steps=3, **ema), **cfg)
    ta, ma = load_state(tmp_path / "a" / CHECKPOINT_NAME)
    tb, mb = load_state(tmp_path / "b" / CHECKPOINT_NAME)
    for group in ("model", "ema", "optimizer", "rng"):
        assert set(ta[group]) == set(tb[group]) and ta[group], group
        for k in ta[group]:
            assert torch.equal(ta[group][k], tb[group][k]), (group, k)
    assert ma["optimizer"] == mb["optimizer"] and ma["step"] == mb["step"] == 3


def test_truncated_checkpoint_is_one_line(tiny_store, tmp_path, capsys):
    run = tmp_path / "run"
    train("lama", tiny_store, run, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    ckpt = run / CHECKPOINT_NAME
    data = ckpt.read_bytes()
    ckpt.write_bytes(data[: len(data) // 2])
    assert main(["predictor", "export", "--run", str(run), "--out", str(tmp_path / "exp")]) == 2
    err = _one_line_error(capsys)
    assert "cannot read training checkpoint" in err and str(ckpt) in err
    ckpt.write_bytes(b"\0" * 64)
    assert main(["predictor", "export", "--run", str(run), "--out", str(tmp_path / "exp")]) == 2
    assert str(ckpt) in _one_line_error(capsys)


def test_checkpoint_lacking_a_key_names_the_file_and_key(tiny_store, tmp_path, capsys):
    run = tmp_path / "run"
    train("lama", tiny_store, run, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    tensors, meta = load_state(run / CHECKPOINT_NAME)
    del meta["train_config"]
    save_state(run / CHECKPOINT_NAME, tensors, meta)
    assert main(["predictor", "export", "--run", str(run), "--out", str(tmp_path / "exp")]) == 2
    err = _one_line_error(capsys)
    assert "lacks 'train_config'" in err and str(run / CHECKPOINT_NAME) in err


def test_nan_weights_in_a_training_checkpoint_are_refused(tiny_store, tmp_path):
    run = tmp_path / "run"
    train("lama", tiny_store, run, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    tensors, meta = load_state(run / CHECKPOINT_NAME)
    key = next(k for k, v in tensors["model"].items() if v.is_floating_point())
    tensors["model"][key] = torch.full_like(tensors["model"][key], float("nan"))
    save_state(run / CHECKPOINT_NAME, tensors, meta)
    with pytest.raises(DataError, match="non-finite"):
        export_checkpoint(run, tmp_path / "exp")
    with pytest.raises(DataError, match="non-finite"):
        train("lama", tiny_store, run, TrainConfig(steps=2, **FAST), model_config=TINY_LAMA)


def _nan_loss_from_call(monkeypatch, n):
    """Make the lama loss NaN from its ``n``-th call on (what a diverging run produces)."""
    from genexplore.predictors.lama import LamaPredictor

    real = LamaPredictor.training_loss
    calls = []

    def patched(self, batch, generator=None):
        calls.append(1)
        loss, logs = real(self, batch, generator)
        return (loss * float("nan") if len(calls) >= n else loss), logs

    monkeypatch.setattr(LamaPredictor, "training_loss", patched)


def test_absurd_lr_is_one_line_and_leaves_nothing(tiny_store, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(_train_argv(tiny_store, out, "--steps", "5", "--lr", "1e30")) == 2
    assert "lr must be in (0, 10]" in _one_line_error(capsys)
    assert not out.exists()


def test_diverged_loss_stops_with_one_line_and_leaves_nothing(tiny_store, tmp_path, capsys,
                                                              monkeypatch):
    _nan_loss_from_call(monkeypatch, 2)
    out = tmp_path / "run"
    assert main(_train_argv(tiny_store, out, "--steps", "5", "--log-every", "1",
                            "--checkpoint-every", "3")) == 2
    err = _one_line_error(capsys)
    assert "diverged" in err and "at step 2" in err and "learning rate lr" in err
    assert not out.exists()  # the run created the folder and saved nothing: all gone
    existing = tmp_path / "existing"
    existing.mkdir()
    assert main(_train_argv(tiny_store, existing, "--steps", "5", "--log-every", "1",
                            "--checkpoint-every", "3")) == 2
    capsys.readouterr()
    assert sorted(p.name for p in existing.iterdir()) in ([], [LOCK_NAME])


def test_divergence_after_a_checkpoint_keeps_it_and_its_log(tiny_store, tmp_path, monkeypatch):
    out = tmp_path / "run"
    train("lama", tiny_store, out, TrainConfig(steps=2, **FAST), model_config=TINY_LAMA)
    before = (out / CHECKPOINT_NAME).read_bytes()
    _nan_loss_from_call(monkeypatch, 2)
    cfg = TrainConfig(steps=6, **{**FAST, "checkpoint_every": 5})
    with pytest.raises(TrainingDivergedError, match="at step 4.*checkpoint of step 2 is kept"):
        train("lama", tiny_store, out, cfg, model_config=TINY_LAMA)
    assert (out / CHECKPOINT_NAME).read_bytes() == before
    rows = (out / "log.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2"]
    assert json.loads((out / "train_config.json").read_text())["train_config"]["steps"] == 2


def test_weights_that_became_nan_are_never_saved(tiny_store, tmp_path, monkeypatch):
    """The loss of the last step was finite, but the update left NaN weights."""
    real = torch.optim.AdamW.step

    def poisoning_step(self, *args, **kwargs):
        out = real(self, *args, **kwargs)
        with torch.no_grad():
            self.param_groups[0]["params"][0].fill_(float("nan"))
        return out

    monkeypatch.setattr(torch.optim.AdamW, "step", poisoning_step)
    out = tmp_path / "run"
    with pytest.raises(TrainingDivergedError, match="weight .* became NaN or infinite"):
        train("lama", tiny_store, out, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    assert not out.exists()


def test_resume_removes_the_temporaries_a_killed_run_left(tiny_store, tmp_path):
    out = tmp_path / "run"
    train("lama", tiny_store, out, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    stale = [out / ".checkpoint.safetensors.k1ll3d9x.safetensors", out / ".checkpoint.pt.ab12cd34.pt",
             out / ".log.csv.zz99yy88.csv", out / "final" / ".model.safetensors.q1w2e3r4.safetensors"]
    for path in stale:
        path.write_bytes(b"half-written")
    keep = out / "notes.txt"
    keep.write_text("mine")
    with (out / "log.csv").open("a") as fh:  # a row the kill cut short
        fh.write("2,0.5")
    train("lama", tiny_store, out, TrainConfig(steps=2, **FAST), model_config=TINY_LAMA)
    assert [p for p in stale if p.exists()] == [] and keep.read_text() == "mine"
    rows = (out / "log.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["1", "2"]
    assert len({len(r.split(",")) for r in rows}) == 1


@pytest.mark.slow
def test_kill_9_during_a_checkpoint_write_then_resume(tiny_store, tmp_path):
    """A real crash in the middle of writing the checkpoint (``os._exit`` inside the write,
    so no cleanup runs): the temporary stays, the resume removes it and finishes."""
    import subprocess

    out = tmp_path / "run"
    script = f"""
import os, sys
import safetensors.torch as st
from tests.helpers.predictors import TINY_LAMA
from genexplore.predictors.train import TrainConfig, train
real = st.save_file
calls = []
def dying(tensors, filename, metadata=None):
    calls.append(1)
    if len(calls) == 2:
        open(filename, "wb").write(b"partial")
        os._exit(9)
    return real(tensors, filename, metadata=metadata)
st.save_file = dying
train("lama", {str(tiny_store)!r}, {str(out)!r},
      TrainConfig(steps=3, **{FAST!r}), model_config=TINY_LAMA)
"""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True)
    assert proc.returncode == 9, proc.stderr
    assert list(out.glob(".checkpoint.safetensors.*"))
    res = train("lama", tiny_store, out, TrainConfig(steps=3, **FAST), model_config=TINY_LAMA)
    assert res.steps == 3 and not list(out.glob(".checkpoint.safetensors.*"))


def test_a_second_writer_is_refused(tiny_store, tmp_path):
    import filelock

    from genexplore.core.fileio import LockedError

    out = tmp_path / "run"
    out.mkdir()
    with filelock.FileLock(str(out / LOCK_NAME), timeout=0):
        with pytest.raises(LockedError, match=f"^training run {out} is being written by "
                           "another process") as info:
            train("lama", tiny_store, out, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
        assert "\n" not in str(info.value)
    assert not (out / "train_config.json").exists()
    train("lama", tiny_store, out, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)


def test_train_config_takes_numpy_scalars_and_refuses_bools():
    cfg = TrainConfig(seed=np.int64(3), steps=np.int32(5), lr=np.float32(1e-3))
    assert cfg.seed == 3 and type(cfg.seed) is int and type(cfg.steps) is int
    for bad in (dict(seed=True), dict(steps=2.0), dict(bf16=1), dict(threads=0),
                dict(device="gpu"), dict(ema_decay=1.0), dict(lr=float("nan"))):
        with pytest.raises(InputError, match=next(iter(bad))):
            TrainConfig(**bad)


def test_a_gpu_run_exports_on_a_cpu_machine(tiny_store, tmp_path):
    run = tmp_path / "run"
    train("lama", tiny_store, run, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    tensors, meta = load_state(run / CHECKPOINT_NAME)
    meta["train_config"]["device"] = "cuda"
    meta["hardware"] = {"device": "cuda", "gpu": "NVIDIA H100"}
    save_state(run / CHECKPOINT_NAME, tensors, meta)
    dest = export_checkpoint(run, tmp_path / "exp")
    card = json.loads((dest / "config.json").read_text())["training"]
    assert card["hardware"]["gpu"] == "NVIDIA H100" and card["steps"] == 1


@pytest.mark.parametrize("step", [-5, 10**30, 3])
def test_a_checkpoint_step_outside_the_runs_steps_is_refused(tiny_store, tmp_path, capsys, step):
    run = tmp_path / "run"
    train("lama", tiny_store, run, TrainConfig(steps=2, **FAST), model_config=TINY_LAMA)
    tensors, meta = load_state(run / CHECKPOINT_NAME)
    meta["step"] = step
    save_state(run / CHECKPOINT_NAME, tensors, meta)
    assert main(["predictor", "export", "--run", str(run), "--out", str(tmp_path / "exp")]) == 2
    err = _one_line_error(capsys)
    assert str(run / CHECKPOINT_NAME) in err and "'step' is" in err and "outside 0..2" in err
    assert not (tmp_path / "exp").exists()
    with pytest.raises(DataError, match=r"'step' is .* outside 0\.\.2"):  # and so is a resume
        train("lama", tiny_store, run, TrainConfig(steps=2, **FAST), model_config=TINY_LAMA)


def test_a_checkpoint_state_nested_too_deep_is_one_line(tiny_store, tmp_path, capsys):
    from safetensors.torch import save_file

    run = tmp_path / "run"
    train("lama", tiny_store, run, TrainConfig(steps=1, **FAST), model_config=TINY_LAMA)
    tensors, meta = load_state(run / CHECKPOINT_NAME)
    flat = {f"{g}/{k}": t for g, named in tensors.items() for k, t in named.items()}
    deep = '{"a": ' + "[" * 100_000 + "]" * 100_000 + "}"
    save_file(flat, str(run / CHECKPOINT_NAME),
              metadata={"format": "genexplore-trainer-state-v1", "state": deep})
    assert main(["predictor", "export", "--run", str(run), "--out", str(tmp_path / "exp")]) == 2
    err = _one_line_error(capsys)
    assert str(run / CHECKPOINT_NAME) in err and "nested more than 64 levels" in err
