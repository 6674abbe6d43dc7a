"""The generic, resumable trainer for every torch predictor family.

``train("lama", "data/train.zarr", "runs/lama", TrainConfig(steps=5000, bf16=True))`` trains
one :class:`~genexplore.predictors.torch_base.TorchPredictor` on batches from
:class:`~genexplore.predictors.data.SnapshotBatches` with AdamW and writes into ``out_dir``:

* ``checkpoint.pt``: everything needed to continue exactly where it stopped (model,
  optimizer, EMA weights, step, torch global and loss-generator RNG states, the data
  iterator's position, accumulated wall time); written every ``checkpoint_every`` steps and at
  the end, atomically (temp file + rename), so a kill at any moment leaves the previous one.
* ``log.csv``: ``step, loss, lr, elapsed_s, samples_per_s`` and whatever extra scalars the
  family's ``training_loss`` returns, averaged over each ``log_every`` steps.  On resume rows
  after the checkpoint's step are dropped (they are recomputed identically).
* ``final/``: ``save_pretrained`` of the trained predictor (the EMA weights when
  ``ema_decay > 0``) with a model card (data, steps, wall time, hardware) in ``config.json``
  and ``MODEL_CARD.md``.
* ``train_config.json``: the resolved configs.

Running it again with the same ``out_dir`` resumes from ``checkpoint.pt`` (``steps`` may be
raised to train longer; the other options must match).  Determinism: with the same seed, data
and thread count, training 4 steps straight and 2 + resume + 2 give the same weights.

Stages: a family that trains in stages (see ``TorchPredictor.training_stages``) is trained
one stage per run, ``TrainConfig(stage="autoencoder")`` and then
``TrainConfig(stage="diffusion")`` with ``init_from=<first run>/final``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.config import check_choice, check_positive, from_dict, to_dict
from genexplore.errors import InputError
from genexplore.fileio import atomic_path, atomic_write_text
from genexplore.predictors.data import DataConfig

CHECKPOINT_NAME = "checkpoint.pt"
LOG_NAME = "log.csv"
FINAL_DIR = "final"
#: TrainConfig fields that may differ between a run and its resumption.
RESUMABLE_CHANGES = ("steps", "checkpoint_every", "log_every", "threads", "progress", "device")


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation options.  ``lr`` is AdamW's peak learning rate, reached after
    ``warmup_steps`` linear warm-up steps; ``lr_schedule`` ``"constant"`` keeps it (so a run can
    be extended), ``"cosine"`` decays it to 10 % at ``steps``.  ``grad_clip``: max global
    gradient norm (0 = off).  ``bf16``: bfloat16 autocast for the forward pass (CPU or GPU).
    ``device``: ``"auto"`` (a GPU when there is one), ``"cpu"`` or ``"cuda[:n]"``.
    ``threads``: torch CPU threads (None = torch's default).  ``ema_decay``: exponential moving
    average of the weights, saved as the final weights (0 = off).  ``stage``: the family's
    training stage (None = its first)."""

    steps: int = 5000
    batch_size: int = 8
    lr: float = 1e-3
    weight_decay: float = 0.0
    warmup_steps: int = 100
    lr_schedule: str = "constant"
    grad_clip: float = 1.0
    bf16: bool = False
    seed: int = 0
    checkpoint_every: int = 200
    log_every: int = 10
    device: str = "auto"
    threads: int | None = None
    ema_decay: float = 0.0
    stage: str | None = None
    progress: bool = True
    data: DataConfig = field(default_factory=DataConfig)

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "checkpoint_every", "log_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"{name} must be a positive integer, got {value!r}")
        if isinstance(self.warmup_steps, bool) or not isinstance(self.warmup_steps, int) \
                or self.warmup_steps < 0:
            raise InputError(f"warmup_steps must be an integer >= 0, got {self.warmup_steps!r}")
        check_positive("lr", self.lr)
        check_positive("weight_decay", self.weight_decay, allow_zero=True)
        check_positive("grad_clip", self.grad_clip, allow_zero=True)
        check_choice("lr_schedule", self.lr_schedule, ("constant", "cosine"))
        if not 0.0 <= self.ema_decay < 1.0:
            raise InputError(f"ema_decay must be in [0, 1), got {self.ema_decay!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            raise InputError(f"threads must be a positive integer or None, got {self.threads!r}")
        if not (self.device in ("auto", "cpu") or str(self.device).startswith("cuda")):
            raise InputError(f"device must be 'auto', 'cpu' or 'cuda[:n]', got {self.device!r}")
        if not isinstance(self.data, DataConfig):
            raise InputError(f"data must be a DataConfig, got {type(self.data).__name__}")

    def lr_at(self, step: int) -> float:
        """Learning rate for optimizer step ``step`` (0-based)."""
        if self.warmup_steps and step < self.warmup_steps:
            return self.lr * (step + 1) / self.warmup_steps
        if self.lr_schedule == "cosine":
            span = max(1, self.steps - self.warmup_steps)
            t = min(1.0, (step - self.warmup_steps) / span)
            return self.lr * (0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * t)))
        return self.lr


@dataclass(frozen=True)
class TrainResult:
    out_dir: Path
    final: Path
    steps: int
    elapsed_s: float
    final_loss: float


def resolve_device(device: str) -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(f"device {device!r} was asked for, but torch sees no CUDA GPU")
    return device


def hardware_summary(device: str) -> dict[str, Any]:
    """What the run ran on, for model cards."""
    import torch

    info: dict[str, Any] = {
        "device": device,
        "cpu": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    if device.startswith("cuda"):
        info["gpu"] = torch.cuda.get_device_name(torch.device(device))
    return info


def _model_config(model_name: str, model_config: Any):
    """The family's predictor class and its validated config (a dict, a config or None)."""
    from genexplore.predictors.registry import predictor_class
    from genexplore.predictors.torch_base import TorchPredictor

    cls = predictor_class(model_name)
    if not issubclass(cls, TorchPredictor):
        raise InputError(f"predictor {model_name!r} has no weights to train")
    if model_config is None:
        model_config = cls.config_class()
    elif isinstance(model_config, dict):
        model_config = from_dict(cls.config_class, model_config)
    elif not isinstance(model_config, cls.config_class):
        raise InputError(
            f"model_config for {model_name!r} must be a {cls.config_class.__name__} or a dict, "
            f"got {type(model_config).__name__}"
        )
    return cls, model_config


def _build(model_name: str, model_config: Any, device: str, seed: int):
    cls, model_config = _model_config(model_name, model_config)
    return cls(model_config, device=device, seed=seed)


def _to_device(batch: dict[str, Any], device: str) -> dict[str, Any]:
    return {k: (v.to(device, non_blocking=True) if hasattr(v, "to") else v)
            for k, v in batch.items()}


class _Ema:
    """Exponential moving average of a module's parameters; buffers (running statistics,
    measured constants) are copied from the live model, never averaged."""

    def __init__(self, model, decay: float) -> None:
        self.decay = decay
        self.state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        self.parameter_names = {name for name, _ in model.named_parameters()}

    def update(self, model) -> None:
        import torch

        with torch.no_grad():
            for k, v in model.state_dict().items():
                if k in self.parameter_names and v.dtype.is_floating_point:
                    self.state[k].mul_(self.decay).add_(v.detach(), alpha=1.0 - self.decay)
                else:
                    self.state[k].copy_(v)


def _config_diff(stored: dict, wanted: dict) -> list[str]:
    keys = sorted(set(stored) | set(wanted))
    return [k for k in keys if stored.get(k) != wanted.get(k)]


def _truncate_log(path: Path, step: int) -> None:
    if not path.is_file():
        return
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return
    kept = [rows[0]] + [r for r in rows[1:] if r and int(float(r[0])) <= step]
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        csv.writer(fh).writerows(kept)


def train(
    model_name: str,
    data_path: str | Path,
    out_dir: str | Path,
    config: TrainConfig | None = None,
    *,
    model_config: Any = None,
    init_from: str | Path | None = None,
    resume: bool = True,
) -> TrainResult:
    """Train ``model_name`` on the store ``data_path`` into ``out_dir`` (module docstring).

    ``model_config``: the family's config (or a dict of its fields; default: its defaults).
    ``init_from``: a ``save_pretrained`` folder of the same family to start from (ignored when
    resuming).  ``resume``: continue from ``out_dir/checkpoint.pt`` if it exists; with
    ``resume=False`` an existing checkpoint is refused rather than overwritten.
    """
    import torch
    from tqdm.auto import tqdm

    from genexplore.datagen.dataset import SnapshotStore
    from genexplore.predictors.base import MapPredictor
    from genexplore.predictors.data import SnapshotBatches, dataset_summary
    from genexplore.predictors.registry import _resolve_name

    config = config or TrainConfig()
    model_name = _resolve_name(model_name)
    store = SnapshotStore.open(data_path)
    out_dir = Path(out_dir)
    ckpt_path = out_dir / CHECKPOINT_NAME
    payload = None
    if ckpt_path.is_file():
        if not resume:
            raise FileExistsError(
                f"{out_dir} already holds a training checkpoint ({CHECKPOINT_NAME}); resume it "
                "(--resume) or choose another --out"
            )
        try:
            payload = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        except Exception as exc:  # a truncated or foreign file
            raise InputError(f"cannot read training checkpoint {ckpt_path}: {exc}") from None
        if payload.get("model_name") != model_name:
            raise InputError(
                f"{ckpt_path} is a checkpoint of {payload.get('model_name')!r}, not "
                f"{model_name!r}; choose another --out"
            )
        stored_train = dict(payload["train_config"])
        wanted_train = to_dict(config)
        diff = [k for k in _config_diff(stored_train, wanted_train) if k not in RESUMABLE_CHANGES]
        if diff:
            raise InputError(
                f"cannot resume {ckpt_path}: training option(s) {', '.join(diff)} differ from the "
                "checkpoint's; use the same options (only steps, checkpoint_every, log_every, "
                "threads, device may change) or choose another --out"
            )
        if model_config is not None:
            wanted_model = to_dict(_model_config(model_name, model_config)[1])
            # the checkpoint's config through the config class, so a field added to the class
            # since (at its default) does not block the resume
            stored_model = to_dict(_model_config(model_name, payload["model_config"])[1])
            if wanted_model != stored_model:
                raise InputError(
                    f"cannot resume {ckpt_path}: the model config differs from the checkpoint's "
                    f"(fields {', '.join(_config_diff(stored_model, wanted_model))})"
                )
        model_config = payload["model_config"]

    if config.threads is not None:
        torch.set_num_threads(config.threads)
    device = resolve_device(config.device)
    predictor = _build(model_name, model_config, device, config.seed)
    if config.stage is not None:
        predictor.set_training_stage(config.stage)
    if init_from is not None and payload is None:
        source = MapPredictor.from_pretrained(init_from, expect=model_name)
        predictor.load_state_dict(source.state_dict())
    params = predictor.trainable_parameters()
    if not params:
        raise InputError(f"{model_name!r} stage {predictor.training_stage!r} has no trainable parameters")
    optimizer = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    data = SnapshotBatches(store, resolution=predictor.resolution, batch_size=config.batch_size,
                           seed=config.seed, config=config.data)
    loss_gen = torch.Generator(device=device)
    loss_gen.manual_seed(int(np.random.SeedSequence([config.seed, 7]).generate_state(1)[0]))
    ema = _Ema(predictor.model, config.ema_decay) if config.ema_decay > 0 else None
    step, elapsed_before = 0, 0.0
    if payload is not None:
        predictor.model.load_state_dict(payload["model"])
        optimizer.load_state_dict(payload["optimizer"])
        data.load_state_dict(payload["data"])
        torch.set_rng_state(payload["torch_rng"])
        loss_gen.set_state(payload["loss_rng"])
        if device.startswith("cuda") and payload.get("cuda_rng") is not None:
            torch.cuda.set_rng_state(payload["cuda_rng"], torch.device(device))
        if ema is not None:
            ema.state = payload["ema"]
        step, elapsed_before = int(payload["step"]), float(payload["elapsed_s"])
        _truncate_log(out_dir / LOG_NAME, step)

    out_dir.mkdir(parents=True, exist_ok=True)
    data_info = dataset_summary(store, config.data.split, config.data.levels)
    atomic_write_text(out_dir / "train_config.json", json.dumps({
        "model_name": model_name, "model_config": to_dict(predictor.config),
        "train_config": to_dict(config), "data": data_info,
        "init_from": str(init_from) if init_from else None}, indent=2) + "\n")

    def save_checkpoint() -> None:
        state = {
            "model_name": model_name,
            "model_config": to_dict(predictor.config),
            "train_config": to_dict(config),
            "model": predictor.model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "ema": ema.state if ema is not None else None,
            "data": data.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "loss_rng": loss_gen.get_state(),
            "cuda_rng": torch.cuda.get_rng_state(torch.device(device))
            if device.startswith("cuda") else None,
            "step": step,
            "elapsed_s": elapsed_before + (time.perf_counter() - t_start),
        }
        with atomic_path(ckpt_path) as tmp:
            torch.save(state, tmp)

    log_path = out_dir / LOG_NAME
    log_fields: list[str] | None = None
    if log_path.is_file() and log_path.stat().st_size:
        with log_path.open(newline="") as fh:
            log_fields = next(csv.reader(fh), None)
    window: list[dict[str, float]] = []
    recent: list[float] = []
    t_start = time.perf_counter()
    t_window = t_start
    predictor.model.train()
    autocast = torch.autocast(device_type=device.split(":")[0], dtype=torch.bfloat16,
                              enabled=config.bf16)
    with tqdm(total=config.steps, initial=step, unit="step", desc=f"train {model_name}",
              disable=not config.progress, dynamic_ncols=True) as bar:
        while step < config.steps:
            batch = _to_device(data.next_batch(), device)
            lr = config.lr_at(step)
            for group in optimizer.param_groups:
                group["lr"] = lr
            with autocast:
                out = predictor.training_loss(batch, generator=loss_gen)
            loss, logs = out if isinstance(out, tuple) else (out, {})
            loss = loss.float()
            if not torch.isfinite(loss):
                raise RuntimeError(f"training loss became {float(loss)} at step {step + 1}; "
                                   "lower --lr or check the data")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, config.grad_clip)
            optimizer.step()
            if ema is not None:
                ema.update(predictor.model)
            step += 1
            value = float(loss.detach())
            recent = (recent + [value])[-100:]
            window.append({"loss": value, **{k: float(v) for k, v in logs.items()}})
            bar.update(1)
            if step % config.log_every == 0 or step == config.steps:
                now = time.perf_counter()
                row = {"step": step, "lr": lr, "elapsed_s": round(elapsed_before + now - t_start, 3),
                       "samples_per_s": round(len(window) * config.batch_size / max(now - t_window, 1e-9), 3)}
                for key in window[0]:
                    row[key] = float(np.mean([w.get(key, np.nan) for w in window]))
                if log_fields is None:
                    log_fields = ["step", "loss", "lr", "elapsed_s", "samples_per_s"] + [
                        k for k in window[0] if k != "loss"]
                    with log_path.open("w", newline="") as fh:
                        csv.writer(fh).writerow(log_fields)
                with log_path.open("a", newline="") as fh:
                    csv.writer(fh).writerow([row.get(k, "") for k in log_fields])
                bar.set_postfix(loss=f"{row['loss']:.4f}")
                window, t_window = [], now
            if step % config.checkpoint_every == 0 or step == config.steps:
                save_checkpoint()

    elapsed = elapsed_before + (time.perf_counter() - t_start)
    predictor.model.eval()
    if ema is not None:
        predictor.model.load_state_dict(ema.state)
    final_loss = float(np.mean(recent)) if recent else float("nan")
    card = {
        "training": {
            "data": data_info,
            "steps": step,
            "batch_size": config.batch_size,
            "wall_time_s": round(elapsed, 1),
            "final_loss_mean_last_100": final_loss,
            "hardware": hardware_summary(device),
            "train_config": to_dict(config),
            "stage": predictor.training_stage,
            "init_from": str(init_from) if init_from else None,
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            **predictor.training_card(),
        }
    }
    final = predictor.save_pretrained(out_dir / FINAL_DIR, **card)
    write_model_card(final / "MODEL_CARD.md", model_name, predictor, card["training"])
    return TrainResult(out_dir, final, step, elapsed, final_loss)


def export_checkpoint(run_dir: str | Path, dest: str | Path) -> Path:
    """Write ``save_pretrained`` of a run's latest ``checkpoint.pt`` into ``dest``.

    For a run that is still training (or was stopped): the weights at its last checkpoint,
    the EMA weights when the run keeps them, with a model card saying how far it got.
    """
    import torch

    from genexplore.datagen.dataset import SnapshotStore
    from genexplore.predictors.data import dataset_summary

    run_dir = Path(run_dir)
    ckpt = run_dir / CHECKPOINT_NAME
    if not ckpt.is_file():
        raise FileNotFoundError(f"{run_dir} has no training checkpoint {CHECKPOINT_NAME}")
    payload = torch.load(ckpt, map_location="cpu", weights_only=False)
    info = json.loads((run_dir / "train_config.json").read_text())
    config = from_dict(TrainConfig, payload["train_config"])
    predictor = _build(payload["model_name"], payload["model_config"], "cpu", 0)
    predictor.model.load_state_dict(payload["ema"] if payload.get("ema") else payload["model"])
    predictor.model.eval()
    try:
        data = dataset_summary(SnapshotStore.open(info["data"]["path"]), config.data.split,
                               config.data.levels)
    except (FileNotFoundError, ValueError):
        data = info["data"]
    recent = _recent_losses(run_dir / LOG_NAME)
    training = {
        "data": data,
        "steps": int(payload["step"]),
        "batch_size": config.batch_size,
        "wall_time_s": round(float(payload["elapsed_s"]), 1),
        "final_loss_mean_last_100": recent,
        "hardware": hardware_summary(resolve_device(config.device)),
        "train_config": to_dict(config),
        "stage": config.stage or predictor.training_stages()[0],
        "init_from": info.get("init_from"),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "exported_from": str(ckpt),
        **predictor.training_card(),
    }
    dest = predictor.save_pretrained(dest, training=training)
    write_model_card(dest / "MODEL_CARD.md", payload["model_name"], predictor, training)
    return dest


def _recent_losses(log_path: Path, n_steps: int = 100) -> float:
    """Mean logged loss over roughly the last ``n_steps`` steps of ``log.csv``."""
    if not log_path.is_file():
        return float("nan")
    with log_path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return float("nan")
    last = int(rows[-1]["step"])
    vals = [float(r["loss"]) for r in rows if int(r["step"]) > last - n_steps]
    return float(np.mean(vals))


def write_model_card(path: Path, model_name: str, predictor: Any, training: dict[str, Any],
                     extra_sections: str = "") -> Path:
    """A short Markdown model card: what, how trained, on what, how long, where."""
    doc = (sys.modules[type(predictor).__module__].__doc__ or "").strip().splitlines()
    hw = training.get("hardware", {})
    data = training.get("data", {})
    lines = [
        f"# {model_name} map predictor",
        "",
        doc[0] if doc else "",
        "",
        "## Training",
        "",
        f"- data: `{data.get('path')}` split `{data.get('split')}`: {data.get('maps')} maps, "
        f"{data.get('snapshots')} snapshots of {data.get('shape')} cells at coverage levels "
        f"{data.get('levels')} (data set seed {data.get('seed')})",
        f"- steps: {training.get('steps')} at batch size {training.get('batch_size')} "
        f"(stage {training.get('stage')!r})",
        f"- wall time: {training.get('wall_time_s', 0) / 60:.1f} min",
        f"- final loss (mean of the last 100 steps): {training.get('final_loss_mean_last_100'):.4f}",
        f"- hardware: {hw.get('device')} ({hw.get('cpu')}, {hw.get('cpu_count')} CPUs, "
        f"{hw.get('torch_threads')} torch threads{', ' + hw['gpu'] if 'gpu' in hw else ''}), "
        f"torch {hw.get('torch')}",
        f"- parameters: {training.get('parameters')}",
        f"- model config: `{json.dumps(to_dict(predictor.config))}`",
        f"- training config: `{json.dumps(training.get('train_config'))}`",
        "",
    ]
    if extra_sections:
        lines += [extra_sections.strip(), ""]
    return atomic_write_text(path, "\n".join(lines))


__all__ = ["TrainConfig", "TrainResult", "train", "export_checkpoint", "write_model_card", "hardware_summary",
           "resolve_device", "CHECKPOINT_NAME", "LOG_NAME", "FINAL_DIR"]
