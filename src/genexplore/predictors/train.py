"""The generic, resumable trainer for every torch predictor family.

``train("lama", "data/train.zarr", "runs/lama", TrainConfig(steps=5000, bf16=True))`` trains
one :class:`~genexplore.predictors.torch_base.TorchPredictor` on batches from
:class:`~genexplore.predictors.data.SnapshotBatches` with AdamW and writes into ``out_dir``:

* ``checkpoint.safetensors``: everything needed to continue exactly where it stopped (model,
  optimizer, EMA weights, step, torch global and loss-generator RNG states, the data
  iterator's position, accumulated wall time); written every ``checkpoint_every`` steps and at
  the end, atomically (temp file + rename), so a kill at any moment leaves the previous one.
  Tensors and JSON only (:mod:`genexplore.predictors.train_state`), so reading it cannot run
  code; the pickle ``checkpoint.pt`` of earlier versions is refused, never loaded.
* ``log.csv``: ``step, loss, lr, elapsed_s, samples_per_s`` and whatever extra scalars the
  family's ``training_loss`` returns, averaged over each ``log_every`` steps
  (:mod:`genexplore.predictors.train_log`).  On resume rows after the checkpoint's step are
  dropped (they are recomputed identically).
* ``final/``: ``save_pretrained`` of the trained predictor (the EMA weights when
  ``ema_decay > 0``) with a model card (data, steps, wall time, hardware) in ``config.json``
  and ``MODEL_CARD.md``.
* ``train_config.json``: the resolved configs (written with the first checkpoint).

Running it again with the same ``out_dir`` resumes from ``checkpoint.safetensors`` (``steps``
may be raised to train longer; the other options must match), first deleting the temporary
files a killed run left.  While it trains, the folder is locked (``.train.lock``): a second
``train`` on it is refused.  Determinism: with the same seed, data
and thread count, training 4 steps straight and 2 + resume + 2 give the same weights.

One run (``_Run``) reads and checks the checkpoint, then sets up (builds the predictor, the
optimizer, the data and the RNGs, and restores them from the checkpoint), then loops over the
steps, each one optimizer step followed, when due, by a log row and a checkpoint, and finally
saves the predictor.

Stages: a family that trains in stages (see ``TorchPredictor.training_stages``) is trained
one stage per run, ``TrainConfig(stage="autoencoder")`` and then
``TrainConfig(stage="diffusion")`` with ``init_from=<first run>/final``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import platform
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.config import (
    check_bool,
    check_choice,
    check_instance,
    check_int,
    check_number,
    check_positive,
    config_differences,
    from_dict,
    resume_refused,
    to_dict,
)
from genexplore.core.errors import DataError, InputError
from genexplore.core.fileio import atomic_write_text, exclusive_lock
from genexplore.predictors import train_log
from genexplore.predictors.data import DataConfig

CHECKPOINT_NAME = "checkpoint.safetensors"
#: The pickle checkpoint of earlier versions: refused, never loaded (see train_state.py).
LEGACY_CHECKPOINT_NAME = "checkpoint.pt"
LOG_NAME = "log.csv"
FINAL_DIR = "final"
TRAIN_CONFIG_NAME = "train_config.json"
LOCK_NAME = ".train.lock"
#: The JSON keys every training checkpoint holds.
STATE_KEYS = ("model_name", "model_config", "train_config", "data", "data_position", "optimizer",
              "step", "elapsed_s")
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
            object.__setattr__(self, name, check_int(name, getattr(self, name), 1))
        object.__setattr__(self, "warmup_steps", check_int("warmup_steps", self.warmup_steps, 0))
        if check_positive("lr", self.lr) > 10.0:  # far beyond any AdamW rate that trains
            raise InputError(f"lr must be in (0, 10] (AdamW's peak learning rate), got {self.lr!r}")
        check_positive("weight_decay", self.weight_decay, allow_zero=True)
        check_positive("grad_clip", self.grad_clip, allow_zero=True)
        check_choice("lr_schedule", self.lr_schedule, ("constant", "cosine"))
        if check_number("ema_decay", self.ema_decay, low=0.0) >= 1.0:
            raise InputError(f"ema_decay must be in [0, 1), got {self.ema_decay!r}")
        check_bool("bf16", self.bf16)
        check_bool("progress", self.progress)
        object.__setattr__(self, "seed", check_int("seed", self.seed, 0, 2**63 - 1))
        if self.threads is not None:
            object.__setattr__(self, "threads", check_int("threads", self.threads, 1, 4096))
        if not (isinstance(self.device, str) and re.fullmatch(r"auto|cpu|cuda(:\d+)?", self.device)):
            raise InputError(f"device must be 'auto', 'cpu' or 'cuda[:n]', got {self.device!r}")
        if self.stage is not None and not isinstance(self.stage, str):
            raise InputError(f"stage must be a stage name or None, got {self.stage!r}")
        check_instance("data", self.data, DataConfig)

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


def _remove_stale_temporaries(out_dir: Path) -> list[Path]:
    """Delete the temporary files a killed run left (``atomic_path`` names them
    ``.<name>.<random><suffix>`` beside their target; a ``kill -9`` between writing one and
    renaming it leaves it behind).  Called with the run's lock held, so no live writer owns
    them."""
    patterns = {out_dir: (CHECKPOINT_NAME, LEGACY_CHECKPOINT_NAME, LOG_NAME, TRAIN_CONFIG_NAME),
                out_dir / FINAL_DIR: ("model.safetensors", "config.json", "MODEL_CARD.md")}
    removed = []
    for folder, names in patterns.items():
        if not folder.is_dir():
            continue
        for name in names:
            for tmp in folder.glob(f".{name}.*"):
                if tmp.is_file() and not tmp.is_symlink():
                    tmp.unlink(missing_ok=True)
                    removed.append(tmp)
    return removed


def _first_non_finite(state: dict[str, Any]) -> str | None:
    import torch

    for key, tensor in state.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            return key
    return None


def _read_checkpoint(ckpt_path: Path) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """The tensors and JSON state of a run's checkpoint, its structure checked."""
    from genexplore.predictors.train_state import load_state

    tensors, meta = load_state(ckpt_path, required=STATE_KEYS)
    for key, kind in (("model_name", str), ("model_config", dict), ("train_config", dict),
                      ("data", dict), ("step", int), ("elapsed_s", (int, float))):
        if not isinstance(meta[key], kind) or isinstance(meta[key], bool):
            raise DataError(f"training checkpoint {ckpt_path}: {key!r} is malformed "
                            f"({type(meta[key]).__name__})")
    # the step drives the learning-rate schedule and the loop's end: a negative one would train
    # with negative rates, a huge one would export at once; no run goes past its own steps
    steps = meta["train_config"].get("steps")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise DataError(f"training checkpoint {ckpt_path}: 'train_config.steps' is malformed "
                        f"({steps!r})")
    if not 0 <= meta["step"] <= steps:
        shown = meta["step"] if abs(meta["step"]) < 10**12 else f"{meta['step']:.3g}"
        raise DataError(f"training checkpoint {ckpt_path}: 'step' is {shown}, outside 0..{steps} "
                        "(the run's steps); the file is damaged")
    if not tensors["model"]:
        raise DataError(f"training checkpoint {ckpt_path} holds no model weights")
    for group in ("model", "ema"):
        bad = _first_non_finite(tensors[group])
        if bad is not None:
            raise DataError(f"training checkpoint {ckpt_path}: {group} weight {bad!r} holds "
                            "non-finite values (NaN or inf); the file is damaged")
    return tensors, meta


def _refuse_legacy(out_dir: Path, action: str) -> None:
    legacy = out_dir / LEGACY_CHECKPOINT_NAME
    if legacy.is_file() and not (out_dir / CHECKPOINT_NAME).is_file():
        raise DataError(
            f"cannot {action} {legacy}: a training checkpoint in the old pickle format, which "
            "genexplore no longer reads (loading a pickle can run code from the file); restart "
            "the run in another output folder (or delete the file to start over in this one)"
        )


class TrainingDivergedError(InputError):
    """The loss or the weights became NaN or infinite (most often: the learning rate is too high)."""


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
    resuming).  ``resume``: continue from ``out_dir/checkpoint.safetensors`` if it exists; with
    ``resume=False`` an existing checkpoint is refused rather than overwritten.

    A run that fails (a diverged loss raises :class:`TrainingDivergedError`, one line) leaves
    the folder as its last checkpoint had it: ``log.csv`` rows past that checkpoint are
    dropped, and a run that never reached its first checkpoint leaves no ``train_config.json``
    or ``log.csv`` (and no folder, when it created the folder).
    """
    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors.registry import _resolve_name

    config = config or TrainConfig()
    check_instance("config", config, TrainConfig)
    model_name = _resolve_name(model_name)
    store = SnapshotStore.open(data_path)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"output folder {out_dir} exists and is not a folder")
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    run = _Run(model_name, store, out_dir, config, model_config, init_from, resume)
    locked = False
    try:
        # one writer per run folder: a second ``train`` on it is refused at once instead of
        # interleaving checkpoints; the OS lock dies with its process, so a run killed with
        # ``kill -9`` never blocks its resume
        with exclusive_lock(out_dir / LOCK_NAME, f"training run {out_dir}"):
            locked = True
            try:
                return run.run()
            except BaseException:
                run.tidy_after_failure()
                raise
    except BaseException:
        if created and locked and run.saved_step is None:
            # nothing of this run is worth keeping: remove the folder it created (empty now
            # but for the lock file, released above)
            with contextlib.suppress(OSError):
                (out_dir / LOCK_NAME).unlink(missing_ok=True)
                out_dir.rmdir()
        raise


@dataclass
class _Parts:
    """What :meth:`_Run._setup` builds: the model and everything that moves it."""

    device: str
    predictor: Any  # a TorchPredictor
    params: list
    optimizer: Any  # torch.optim.AdamW
    data: Any  # SnapshotBatches
    loss_gen: Any  # torch.Generator of the loss's randomness
    ema: _Ema | None
    autocast: Any  # torch.autocast (bfloat16 when ``bf16``, else disabled)
    #: what the run records in its checkpoints and ``train_config.json``
    run_info: dict[str, Any]


class _Run:
    """One call of :func:`train`: reads the checkpoint, builds everything, runs the loop
    (setup, then per step: the step, a log row and a checkpoint when due; then the final
    save)."""

    def __init__(self, model_name, store, out_dir, config, model_config, init_from, resume):
        self.model_name, self.store, self.out_dir = model_name, store, out_dir
        self.config, self.model_config, self.init_from = config, model_config, init_from
        self.resume = resume
        self.ckpt_path = out_dir / CHECKPOINT_NAME
        self.log_path = out_dir / LOG_NAME
        #: the step of the newest checkpoint on disk (None: none); set once training started
        self.saved_step: int | None = None
        self.started = False
        #: optimizer steps done, the runs before a resume included
        self.step = 0
        #: wall time of the runs before this one (from the checkpoint), and when this one's
        #: first step began (:func:`time.perf_counter`)
        self.elapsed_before = 0.0
        self.t_start = 0.0

    # -- reading and checking the checkpoint ---------------------------------------------------
    def _resume_state(self):
        out_dir, config, model_name = self.out_dir, self.config, self.model_name
        has_legacy = (out_dir / LEGACY_CHECKPOINT_NAME).is_file()
        if not self.ckpt_path.is_file() and not has_legacy:
            return None, None
        if not self.resume:
            raise FileExistsError(
                f"{out_dir} already holds a training checkpoint "
                f"({CHECKPOINT_NAME if self.ckpt_path.is_file() else LEGACY_CHECKPOINT_NAME}); "
                "resume it or choose another output folder"
            )
        _refuse_legacy(out_dir, "resume")
        tensors, meta = _read_checkpoint(self.ckpt_path)
        ckpt_path = self.ckpt_path
        if meta["model_name"] != model_name:
            raise InputError(
                f"{ckpt_path} is a checkpoint of {meta['model_name']!r}, not "
                f"{model_name!r}; choose another output folder"
            )
        stored_train = dict(meta["train_config"])
        wanted_train = to_dict(config)
        diff = [d for d in config_differences(stored_train, wanted_train)
                if d.path.split(".")[0] not in RESUMABLE_CHANGES]
        if diff:
            raise InputError(resume_refused(
                f"training checkpoint {ckpt_path}", diff,
                "use the same training options (only steps, checkpoint_every, log_every, threads and "
                "device may change) or another output folder"))
        # the checkpoint's config through the config class, so a field added to the class
        # since (at its default) does not block the resume
        stored_model = to_dict(_model_config(model_name, meta["model_config"])[1])
        if self.model_config is not None:
            wanted_model = to_dict(_model_config(model_name, self.model_config)[1])
            if wanted_model != stored_model:
                raise InputError(resume_refused(
                    f"training checkpoint {ckpt_path}", config_differences(stored_model, wanted_model),
                    "the model config differs from the checkpoint's: use the same model options or "
                    "another output folder"))
        self.model_config = meta["model_config"]
        return tensors, meta

    def _restore(self, tensors, meta, predictor, optimizer, data, loss_gen, ema, device):
        import torch

        from genexplore.predictors.train_state import join_optimizer_state

        src = self.ckpt_path
        predictor.load_state_dict(tensors["model"])
        try:
            optimizer.load_state_dict(join_optimizer_state(
                tensors["optimizer"], meta.get("optimizer"), optimizer.state_dict(), src))
        except (ValueError, KeyError, RuntimeError) as exc:
            raise DataError(f"training checkpoint {src}: the optimizer state does not fit "
                            f"the model ({exc})") from None
        if not isinstance(meta["data_position"], dict):
            raise DataError(f"training checkpoint {src}: 'data_position' is malformed")
        data.load_state_dict(meta["data_position"])
        rng = tensors["rng"]
        for key in ("torch", "loss"):
            if key not in rng or rng[key].dtype != torch.uint8:
                raise DataError(f"training checkpoint {src} lacks the {key} random state")
        try:
            torch.set_rng_state(rng["torch"])
            loss_gen.set_state(rng["loss"])
            if device.startswith("cuda") and "cuda" in rng:
                torch.cuda.set_rng_state(rng["cuda"], torch.device(device))
        except RuntimeError as exc:
            raise DataError(f"training checkpoint {src}: a random state is malformed ({exc})") from None
        if ema is not None:
            if set(tensors["ema"]) != set(ema.state):
                raise DataError(f"training checkpoint {src} holds no EMA weights for this model")
            ema.state = {k: v.to(device) for k, v in tensors["ema"].items()}
        return int(meta["step"]), float(meta["elapsed_s"])

    # -- setup ---------------------------------------------------------------------------------
    def _setup(self) -> _Parts:
        """Build the predictor, optimizer, data and RNGs (in that order: each draws on the
        seed), restore them and the step from the checkpoint, and prepare ``log.csv``."""
        import torch

        from genexplore.predictors.base import MapPredictor
        from genexplore.predictors.data import SnapshotBatches, dataset_summary
        from genexplore.predictors.registry import read_checkpoint_config

        config, model_name, init_from = self.config, self.model_name, self.init_from
        _remove_stale_temporaries(self.out_dir)
        tensors, meta = self._resume_state()

        if config.threads is not None:
            torch.set_num_threads(config.threads)
        device = resolve_device(config.device)
        predictor = _build(model_name, self.model_config, device, config.seed)
        if config.stage is not None:
            predictor.set_training_stage(config.stage)
        if init_from is not None and meta is None:
            # a family may start from another's weights when the network is the same
            # (``init_from_families``, e.g. maskgit from lama); any other family is refused
            family = read_checkpoint_config(init_from).get("predictor")
            allowed = (model_name, *getattr(predictor, "init_from_families", ()))
            source = MapPredictor.from_pretrained(
                init_from, expect=family if family in allowed else model_name)
            predictor.load_state_dict(source.state_dict())
        params = predictor.trainable_parameters()
        if not params:
            raise InputError(f"{model_name!r} stage {predictor.training_stage!r} has no trainable parameters")
        optimizer = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
        data = SnapshotBatches(self.store, resolution=predictor.resolution,
                               batch_size=config.batch_size, seed=config.seed, config=config.data)
        loss_gen = torch.Generator(device=device)
        loss_gen.manual_seed(int(np.random.SeedSequence([config.seed, 7]).generate_state(1)[0]))
        ema = _Ema(predictor.model, config.ema_decay) if config.ema_decay > 0 else None
        if meta is not None:
            self.step, self.elapsed_before = self._restore(tensors, meta, predictor, optimizer,
                                                           data, loss_gen, ema, device)
            train_log.truncate(self.log_path, self.step)
            self.saved_step = self.step
        else:
            # rows of an earlier attempt that never reached a checkpoint describe nothing kept
            self.log_path.unlink(missing_ok=True)
        del tensors
        run_info = {"model_name": model_name, "model_config": to_dict(predictor.config),
                    "train_config": to_dict(config),
                    "data": dataset_summary(self.store, config.data.split, config.data.levels),
                    "init_from": str(init_from) if init_from else (meta or {}).get("init_from"),
                    "hardware": hardware_summary(device)}
        self.started = True
        autocast = torch.autocast(device_type=device.split(":")[0], dtype=torch.bfloat16,
                                  enabled=config.bf16)
        return _Parts(device, predictor, params, optimizer, data, loss_gen, ema, autocast,
                      run_info)

    # -- the run -------------------------------------------------------------------------------
    def run(self) -> TrainResult:
        from tqdm.auto import tqdm

        parts = self._setup()
        config = self.config
        self.t_start = time.perf_counter()
        log = train_log.TrainLog(self.log_path, config.batch_size, self.t_start)
        parts.predictor.model.train()
        with tqdm(total=config.steps, initial=self.step, unit="step",
                  desc=f"train {self.model_name}", disable=not config.progress,
                  dynamic_ncols=True) as bar:
            while self.step < config.steps:
                lr = self._step(parts, log)
                bar.update(1)
                last = self.step == config.steps
                if self.step % config.log_every == 0 or last:
                    now = time.perf_counter()
                    row = log.write(self.step, lr, self.elapsed_before + now - self.t_start, now)
                    bar.set_postfix(loss=f"{row['loss']:.4f}")
                if self.step % config.checkpoint_every == 0 or last:
                    self._save_checkpoint(parts)
        return self._finish(parts, log.final_loss)

    def _step(self, parts: _Parts, log: train_log.TrainLog) -> float:
        """One optimizer step on the next batch (its loss and scalars go to ``log``); returns
        the step's learning rate."""
        import torch

        config = self.config
        batch = _to_device(parts.data.next_batch(), parts.device)
        lr = config.lr_at(self.step)
        for group in parts.optimizer.param_groups:
            group["lr"] = lr
        with parts.autocast:
            out = parts.predictor.training_loss(batch, generator=parts.loss_gen)
        loss, logs = out if isinstance(out, tuple) else (out, {})
        loss = loss.float()
        if not torch.isfinite(loss):
            raise TrainingDivergedError(
                f"training diverged: the loss became {float(loss.detach())} at step {self.step + 1} "
                f"(learning rate {lr:g}); lower the peak learning rate lr ({config.lr:g}) or check the "
                f"data; {self._kept()}"
            )
        parts.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if config.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(parts.params, config.grad_clip)
        parts.optimizer.step()
        if parts.ema is not None:
            parts.ema.update(parts.predictor.model)
        self.step += 1
        log.add(float(loss.detach()), logs)
        return lr

    def _save_checkpoint(self, parts: _Parts) -> None:
        """Write ``train_config.json``, then the checkpoint of this step (refused when a weight
        is not finite: a diverged run keeps its last good checkpoint)."""
        import torch

        from genexplore.predictors.train_state import save_state, split_optimizer_state

        config, step, ema, device = self.config, self.step, parts.ema, parts.device
        model_state = parts.predictor.model.state_dict()
        for group, state in (("model", model_state), ("EMA", ema.state if ema is not None else {})):
            bad = _first_non_finite(state)
            if bad is not None:
                raise TrainingDivergedError(
                    f"training diverged: {group} weight {bad!r} became NaN or infinite by "
                    f"step {step} (learning rate {config.lr_at(step - 1):g}); lower the peak learning "
                    f"rate lr ({config.lr:g}) or check the data; {self._kept()}"
                )
        opt_tensors, opt_part = split_optimizer_state(parts.optimizer.state_dict())
        rng = {"torch": torch.get_rng_state(), "loss": parts.loss_gen.get_state()}
        if device.startswith("cuda"):
            rng["cuda"] = torch.cuda.get_rng_state(torch.device(device))
        run_info = parts.run_info
        state_meta = {
            **run_info,
            "optimizer": opt_part,
            "data_position": parts.data.state_dict(),
            "step": step,
            "elapsed_s": self.elapsed_before + (time.perf_counter() - self.t_start),
        }
        # train_config.json first: a checkpoint never exists without it
        atomic_write_text(self.out_dir / TRAIN_CONFIG_NAME, json.dumps(
            {k: run_info[k] for k in ("model_name", "model_config", "train_config", "data",
                                      "init_from")}, indent=2) + "\n")
        save_state(self.ckpt_path, {
            "model": model_state, "optimizer": opt_tensors,
            "ema": ema.state if ema is not None else {}, "rng": rng}, state_meta)
        (self.out_dir / LEGACY_CHECKPOINT_NAME).unlink(missing_ok=True)
        self.saved_step = step

    def _finish(self, parts: _Parts, final_loss: float) -> TrainResult:
        """Save the trained predictor (the EMA weights when kept) with its model card."""
        config, predictor, ema = self.config, parts.predictor, parts.ema
        elapsed = self.elapsed_before + (time.perf_counter() - self.t_start)
        predictor.model.eval()
        if ema is not None:
            predictor.model.load_state_dict(ema.state)
        card = {
            "training": {
                "data": parts.run_info["data"],
                "steps": self.step,
                "batch_size": config.batch_size,
                "wall_time_s": round(elapsed, 1),
                "final_loss_mean_last_100": final_loss,
                "hardware": hardware_summary(parts.device),
                "train_config": to_dict(config),
                "stage": predictor.training_stage,
                "init_from": parts.run_info["init_from"],
                "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                **predictor.training_card(),
            }
        }
        final = predictor.save_pretrained(self.out_dir / FINAL_DIR, **card)
        write_model_card(final / "MODEL_CARD.md", self.model_name, predictor, card["training"])
        return TrainResult(self.out_dir, final, self.step, elapsed, final_loss)

    def _kept(self) -> str:
        if self.saved_step is None:
            return "nothing was saved"
        return f"the checkpoint of step {self.saved_step} is kept (resume continues from it)"

    def tidy_after_failure(self) -> None:
        """Leave the folder as its newest checkpoint had it (see :func:`train`)."""
        if not self.started:
            return
        if self.saved_step is None:
            for name in (TRAIN_CONFIG_NAME, LOG_NAME):
                (self.out_dir / name).unlink(missing_ok=True)
        else:
            train_log.truncate(self.log_path, self.saved_step)


def export_checkpoint(run_dir: str | Path, dest: str | Path) -> Path:
    """Write ``save_pretrained`` of a run's latest ``checkpoint.safetensors`` into ``dest``.

    For a run that is still training (or was stopped): the weights at its last checkpoint,
    the EMA weights when the run keeps them, with a model card saying how far it got.
    """
    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors.data import dataset_summary

    run_dir = Path(run_dir)
    ckpt = run_dir / CHECKPOINT_NAME
    _refuse_legacy(run_dir, "export")
    if not ckpt.is_file():
        raise FileNotFoundError(f"{run_dir} has no training checkpoint {CHECKPOINT_NAME}")
    tensors, meta = _read_checkpoint(ckpt)
    try:
        config = from_dict(TrainConfig, meta["train_config"])
    except (TypeError, ValueError) as exc:
        raise DataError(f"training checkpoint {ckpt}: its train_config is malformed: {exc}") from None
    predictor = _build(meta["model_name"], meta["model_config"], "cpu", 0)
    predictor.load_state_dict(tensors["ema"] if tensors["ema"] else tensors["model"])
    predictor.model.eval()
    data = meta["data"]
    if isinstance(data.get("path"), str):
        try:
            data = dataset_summary(SnapshotStore.open(data["path"]), config.data.split,
                                   config.data.levels)
        except (FileNotFoundError, InputError):  # the store moved or changed since
            pass
    recent = train_log.recent_mean_loss(run_dir / LOG_NAME)
    training = {
        "data": data,
        "steps": int(meta["step"]),
        "batch_size": config.batch_size,
        "wall_time_s": round(float(meta["elapsed_s"]), 1),
        "final_loss_mean_last_100": recent,
        # where it trained (a GPU run exports on a CPU machine too)
        "hardware": meta["hardware"] if isinstance(meta.get("hardware"), dict)
        else {"device": config.device},
        "train_config": to_dict(config),
        "stage": config.stage or predictor.training_stages()[0],
        "init_from": meta.get("init_from"),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "exported_from": str(ckpt),
        **predictor.training_card(),
    }
    dest = predictor.save_pretrained(dest, training=training)
    write_model_card(dest / "MODEL_CARD.md", meta["model_name"], predictor, training)
    return dest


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


__all__ = ["TrainConfig", "TrainResult", "TrainingDivergedError", "train", "export_checkpoint",
           "write_model_card", "hardware_summary", "resolve_device", "CHECKPOINT_NAME", "LOG_NAME",
           "FINAL_DIR"]
