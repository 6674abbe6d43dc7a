"""A learned error head: a small CNN that says, per cell, how likely the predicted map is wrong.

In the manner of 4CNet's confidence network, the head sees what a robot has -- the encoded
observation (:func:`genexplore.predictors.encoding.encode`: ``image`` and ``mask`` at model
resolution) and the predictor's occupancy probability ``p`` brought to the same resolution --
and outputs, per cell, the probability that the thresholded prediction ``p >= 0.5`` disagrees
with the truth.  It is trained for exactly the detection that
:mod:`genexplore.experiment.uncertainty` scores (AUROC / AP of the wrong unknown observable
cells): label ``wrong = (p >= 0.5) != truth_occupied``, binary cross-entropy over the unknown
observable cells only, computed at map resolution (the head's logits are brought up with the
decoder's bilinear matrix, so the loss is on the cells that are scored).

Decisions:

* **Where it lives.**  The network, its training and its checkpoint format are a predictor's
  business (they need torch and the shipped ``lama``), so they live here, in ``predictors/``.
  The *signal* (:class:`ErrorHeadSignal`, an :class:`~genexplore.uncertainty.signals.UncertaintySignal`)
  is defined here too, but ``uncertainty/`` lies below ``predictors/`` and must not import it;
  the mission, the layer that wires predictors and signals together, registers it by name
  (``error-head``, a lazy ``"module:attr"`` entry in the signal registry, so nothing heavy is
  imported until a trial asks for it): ``MissionConfig(entropy="error-head")``,
  ``genexplore experiment --entropy error-head`` and the ``generative-error-head`` setting.
  The mission's defaults and its scored signals are unchanged.
* **Inputs.**  Four channels at the model resolution (128, ``lama``'s): the signed image
  ``2 * image - 1``, the mask, the signed probability ``2 p - 1`` and the confidence
  ``|2 p - 1|``.  ``p`` is the map-resolution prediction (what every signal receives, observed
  cells restored) area-averaged to the model resolution the way :func:`encode` averages the
  map, so the head works from the same numbers in training and in a trial, whatever predictor
  produced them (it is trained on ``lama``'s errors; on another predictor it is a heuristic).
* **Network.**  Cheap: a 3x3 stem, two stride-2 stages with dilated 3x3 convolutions (a
  receptive field of about 50 model pixels, ~80 cells at 200 x 200, enough to see how far a
  cell is from what was observed and what surrounds it), bilinear upsampling with skip
  connections, a 1x1 head; ReLU, no normalisation (batch statistics would differ between a
  training batch and one mission map).  8 base channels, 10,961 parameters, a few
  milliseconds per 200 x 200 map on one thread.
* **Output.**  The signal's value is the head's probability of error in ``[0, 1]`` (like the
  ``oracle``'s binary error, of which it is an estimate), not bits; 0 on observed cells.
  Summed over a reward box it is the expected number of wrong cells there.
* **Training** (:func:`train`): snapshots of a store, the frozen predictor's probabilities on
  them (computed once and cached in the run folder), AdamW, dihedral augmentation (the maps
  are square; the encoder and the decoder commute with flips and rotations), one torch thread.
  It checkpoints atomically every ``checkpoint_every`` steps
  (:func:`genexplore.predictors.train_state.save_state`: weights, optimizer, RNG and the step)
  and resumes from there when run again; the data order is a function of the seed and the
  step, so an interrupted run continues the same sequence.  The generic trainer
  (:mod:`genexplore.predictors.train`) is built around a predictor family whose batches come
  from the store alone; this head's batches need a second network's output, so a short loop
  of its own is the clearer fit.
* **Loading** never executes code: ``config.json`` (bounded read, validated as
  :class:`ErrorHeadConfig`) and ``model.safetensors`` (safetensors, every tensor's name and
  shape checked against the config's network, no NaN or infinity); a damaged file is refused
  with one :class:`~genexplore.core.errors.InputError` / ``DataError`` line naming it.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from genexplore.core.config import check_int, check_positive, from_dict, to_dict
from genexplore.core.errors import DataError, InputError
from genexplore.uncertainty.signals import UncertaintySignal
from genexplore.world.grid import OCCUPIED, UNKNOWN, _check_cells

#: The signal's name in the signal registry (the mission registers it).
SIGNAL_NAME = "error-head"
#: The format tag of an error-head checkpoint's ``config.json``.
HEAD_FORMAT = "genexplore-error-head-v1"
CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
#: The shipped checkpoint (trained on ``lama``'s predictions; see its MODEL_CARD.md).
SHIPPED = Path(__file__).resolve().parent.parent / "checkpoints" / "error-head"
#: Labels of a training example, per cell: not scored, right, wrong.
IGNORE, RIGHT, WRONG = 0, 1, 2
N_INPUTS = 4


@dataclass(frozen=True)
class ErrorHeadConfig:
    """``resolution``: model input in pixels (a multiple of 4); ``channels``: base channels
    (the two downsampled stages have twice as many)."""

    resolution: int = 128
    channels: int = 8

    def __post_init__(self) -> None:
        check_int("resolution", self.resolution, 8, 1024)
        if self.resolution % 4:
            raise InputError(f"resolution must be a multiple of 4, got {self.resolution}")
        check_int("channels", self.channels, 1, 256)


def build_network(config: ErrorHeadConfig):
    """The head: ``forward(x [B, 4, S, S]) -> logits [B, 1, S, S]``."""
    import torch.nn.functional as F
    from torch import nn

    c = int(config.channels)

    def conv(a: int, b: int, *, stride: int = 1, dilation: int = 1) -> nn.Module:
        return nn.Conv2d(a, b, 3, stride=stride, padding=dilation, dilation=dilation)

    class ErrorNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.stem = conv(N_INPUTS, c)
            self.down1 = conv(c, 2 * c, stride=2)
            self.mid1 = nn.Sequential(conv(2 * c, 2 * c, dilation=2), nn.ReLU(), conv(2 * c, 2 * c, dilation=4))
            self.down2 = conv(2 * c, 2 * c, stride=2)
            self.mid2 = conv(2 * c, 2 * c, dilation=2)
            self.skip = nn.Conv2d(c, c, 1)
            self.fuse = nn.Conv2d(2 * c, c, 1)
            self.head = nn.Conv2d(c, 1, 1)

        def forward(self, x):
            f0 = F.relu(self.stem(x))
            f1 = F.relu(self.down1(f0))
            f1 = F.relu(f1 + self.mid1(f1))
            f2 = F.relu(self.down2(f1))
            f2 = F.relu(f2 + self.mid2(f2))
            up = f1 + F.interpolate(f2, scale_factor=2.0, mode="bilinear", align_corners=False)
            # a 1x1 convolution commutes with bilinear upsampling: fusing at half resolution
            # is the 1x1 fusion of the concatenated full-resolution features, at a quarter of the cost
            up = F.interpolate(self.fuse(up), scale_factor=2.0, mode="bilinear", align_corners=False)
            return self.head(F.relu(self.skip(f0) + up))

    return ErrorNet()


# -- inputs ------------------------------------------------------------------------------------
def error_inputs(observed_cells: np.ndarray, probability: np.ndarray, resolution: int) -> np.ndarray:
    """The head's input ``float32 [4, S, S]`` from the observed cells ``uint8 [H, W]`` and the
    map-resolution occupancy probability ``[H, W]`` (module docstring)."""
    from genexplore.predictors.encoding import area_matrix, encode

    _check_cells(observed_cells, "observed_cells")
    p = np.asarray(probability, dtype=np.float64)
    if p.shape != observed_cells.shape:
        raise InputError(f"probability shape {p.shape} differs from observed_cells {observed_cells.shape}")
    enc = encode(observed_cells, resolution)
    h, w = p.shape
    side = max(h, w)
    padded = np.zeros((side, side))  # padding is known free, as the encoder has it
    padded[:h, :w] = p
    if side != resolution:
        a = area_matrix(side, resolution)
        padded = a @ padded @ a.T
    prob = np.clip(padded, 0.0, 1.0)
    signed = 2.0 * prob - 1.0
    return np.stack([2.0 * enc.image - 1.0, enc.mask, signed, np.abs(signed)]).astype(np.float32)


def _upsampler(resolution: int, side: int) -> np.ndarray:
    """``float32 [side, S]``: the decoder's bilinear matrix (identity-like when equal sizes)."""
    from genexplore.predictors.encoding import area_matrix, bilinear_matrix

    if side == resolution:
        return np.eye(side, dtype=np.float32)
    if resolution < side:
        return bilinear_matrix(resolution, side)
    return area_matrix(resolution, side).astype(np.float32)


def error_labels(observed_cells: np.ndarray, probability: np.ndarray, truth_cells: np.ndarray) -> np.ndarray:
    """``uint8 [H, W]``: :data:`WRONG` / :data:`RIGHT` on unknown observable cells (``p >= 0.5``
    against the truth), :data:`IGNORE` elsewhere."""
    from genexplore.world.grid import observable_mask

    scored = (observed_cells == UNKNOWN) & observable_mask(truth_cells)
    wrong = (np.asarray(probability) >= 0.5) != (truth_cells == OCCUPIED)
    out = np.full(observed_cells.shape, IGNORE, dtype=np.uint8)
    out[scored] = np.where(wrong[scored], WRONG, RIGHT)
    return out


# -- the head ----------------------------------------------------------------------------------
class ErrorHead:
    """A trained (or fresh) error head: :meth:`predict` gives the probability of error per cell."""

    def __init__(self, config: ErrorHeadConfig | None = None, *, seed: int = 0) -> None:
        import torch

        self.config = config if config is not None else ErrorHeadConfig()
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.model = build_network(self.config)
        self.model.eval()
        self.card: dict[str, Any] = {}

    def logits(self, inputs: np.ndarray) -> np.ndarray:
        """Model-resolution logits ``float32 [B, S, S]`` of inputs ``[B, 4, S, S]``."""
        import torch

        with torch.inference_mode():
            out = self.model(torch.from_numpy(np.ascontiguousarray(inputs, dtype=np.float32)))
        return out[:, 0].numpy()

    def predict(self, observed_cells: np.ndarray, probability: np.ndarray) -> np.ndarray:
        """Probability that ``probability >= 0.5`` is wrong, ``float64 [H, W]`` in (0, 1)."""
        x = error_inputs(observed_cells, probability, self.config.resolution)
        logit = self.logits(x[None])[0]
        h, w = observed_cells.shape
        u = _upsampler(self.config.resolution, max(h, w))
        full = (u @ logit @ u.T)[:h, :w]
        return 1.0 / (1.0 + np.exp(-full.astype(np.float64)))

    # -- files ----------------------------------------------------------------------------
    def save(self, folder: str | Path, **card: Any) -> Path:
        """Write ``config.json`` and ``model.safetensors`` into ``folder`` (each atomically)."""
        from safetensors.torch import save_file

        from genexplore.core.fileio import atomic_path, atomic_write_text

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().contiguous().cpu() for k, v in self.model.state_dict().items()}
        with atomic_path(folder / WEIGHTS_NAME) as tmp:
            save_file(state, str(tmp))
        payload = {"format": HEAD_FORMAT, "config": to_dict(self.config), **card}
        atomic_write_text(folder / CONFIG_NAME, json.dumps(payload, indent=2) + "\n")
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "ErrorHead":
        """The head in ``folder`` (see the module docstring: no code runs, shapes checked)."""
        from genexplore.core.fileio import read_json_file

        folder = Path(folder)
        payload = read_json_file(folder / CONFIG_NAME, "error-head config", max_bytes=1 << 20)
        if not isinstance(payload, dict) or payload.get("format") != HEAD_FORMAT:
            got = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
            raise InputError(f"{folder / CONFIG_NAME} is not an error-head config "
                             f"(format {got!r}, expected {HEAD_FORMAT!r})")
        try:
            config = from_dict(ErrorHeadConfig, payload.get("config", {}))
        except (TypeError, ValueError) as exc:
            raise InputError(f"{folder / CONFIG_NAME}: config is not an error head's: {exc}") from None
        head = cls(config)
        head.load_weights(folder / WEIGHTS_NAME)
        head.card = {k: v for k, v in payload.items() if k != "config"}
        return head

    def load_weights(self, path: str | Path) -> None:
        """Read ``path`` (safetensors) into the network, refusing any mismatch in one line."""
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        from genexplore.predictors.base import check_finite_weights

        path = Path(path)
        if not path.is_file():
            raise InputError(f"error-head weights {path} do not exist")
        try:
            state = load_file(str(path))
        except (SafetensorError, OSError, ValueError) as exc:
            raise DataError(f"cannot read error-head weights {path}: {exc}") from None
        own = self.model.state_dict()
        bad = sorted(set(own) ^ set(state)) + sorted(
            k for k in set(own) & set(state) if tuple(own[k].shape) != tuple(state[k].shape))
        if bad:
            raise DataError(f"error-head weights {path} do not match its config "
                            f"({len(bad)} tensors missing, unexpected or of another shape, e.g. {bad[0]})")
        check_finite_weights(state, path)
        self.model.load_state_dict(state, strict=True)
        self.model.eval()


@functools.lru_cache(maxsize=4)
def load_head(folder: str | None = None) -> ErrorHead:
    """The head in ``folder`` (default: the shipped one), loaded once per process."""
    return ErrorHead.load(SHIPPED if folder is None else Path(folder))


class ErrorHeadSignal(UncertaintySignal):
    """``error-head``: the shipped head's probability that the latest (sample-mean) prediction
    is wrong, per cell, in ``[0, 1]`` (0 on observed cells; 0.5 before the first update)."""

    name = SIGNAL_NAME
    folder: str | None = None  # None: the shipped checkpoint

    def _reset_state(self) -> None:
        self._error = np.full(self.shape, 0.5)

    def _fold(self, pred, obs, truth) -> None:
        p = pred[0] if pred.shape[0] == 1 else pred.mean(axis=0, dtype=np.float64)
        self._error = load_head(self.folder).predict(obs, p)

    def _raw(self) -> np.ndarray:
        return self._error


def error_head_signal(folder: str | Path) -> type[ErrorHeadSignal]:
    """A signal class using the head in ``folder`` (for :func:`register_signal` under a name of
    one's own); the folder is read when the first signal is updated."""
    return type("ErrorHeadSignalAt", (ErrorHeadSignal,), {"folder": str(Path(folder).resolve())})


# -- data ----------------------------------------------------------------------------------
def build_examples(store: Any, split: str, rows: np.ndarray, predictor: Any, resolution: int,
                   *, batch: int = 16, progress: bool = False) -> dict[str, np.ndarray]:
    """Inputs ``float16 [N, 4, S, S]``, labels ``uint8 [N, H, W]`` and the predictions
    ``float16 [N, H, W]`` of the snapshot ``rows`` of ``store`` under ``predictor``."""
    inputs, labels, probs = [], [], []
    t0 = time.time()
    for i in range(0, len(rows), batch):
        snaps, truths = store.read(split, rows[i: i + batch])
        pred = predictor.predict_many(list(snaps))[:, 0]
        for c, p, t in zip(snaps, pred, truths):
            inputs.append(error_inputs(c, p, resolution).astype(np.float16))
            labels.append(error_labels(c, p, t))
            probs.append(p.astype(np.float16))
        if progress:
            print(f"examples {min(i + batch, len(rows))}/{len(rows)} ({time.time() - t0:.0f} s)", flush=True)
    return {"inputs": np.stack(inputs), "labels": np.stack(labels), "probs": np.stack(probs),
            "rows": np.asarray(rows, dtype=np.int64)}


def pick_rows(store: Any, split: str, levels: Sequence[float], n: int, seed: int) -> np.ndarray:
    """``n`` snapshot rows of ``split`` at ``levels``, drawn without replacement (sorted)."""
    rows = store.index(split, levels=levels)
    if n < len(rows):
        rng = np.random.default_rng(np.random.SeedSequence([seed, 23]))
        rows = rows[np.sort(rng.choice(len(rows), size=n, replace=False))]
    return rows


def _dihedral(arr: np.ndarray, k: int) -> np.ndarray:
    """``arr [..., S, S]`` under the dihedral element ``k`` in 0..7 (rotation k % 4, flip k >= 4)."""
    out = np.rot90(arr, k % 4, axes=(-2, -1))
    return out[..., ::-1] if k >= 4 else out


def _batch_indices(n: int, batch: int, step: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Examples and dihedral elements of training step ``step``: a function of (seed, step)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, step]))
    return rng.integers(0, n, size=batch), rng.integers(0, 8, size=batch)


def train(run_dir: str | Path, data: dict[str, np.ndarray], *, steps: int = 3000, batch: int = 16,
          lr: float = 2e-3, seed: int = 0, checkpoint_every: int = 200,
          config: ErrorHeadConfig | None = None, progress: bool = False) -> ErrorHead:
    """Train (or resume) a head on ``data`` (:func:`build_examples`); returns the trained head.

    ``run_dir/checkpoint.safetensors`` holds the state every ``checkpoint_every`` steps; a
    second call with the same folder continues from it (and refuses another config)."""
    import torch
    import torch.nn.functional as F

    from genexplore.predictors.train_state import (
        join_optimizer_state,
        load_state,
        save_state,
        split_optimizer_state,
    )

    check_int("steps", steps, 1)
    check_int("batch", batch, 1, 4096)
    check_positive("lr", lr)
    check_int("checkpoint_every", checkpoint_every, 1)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt = run_dir / "checkpoint.safetensors"
    config = config if config is not None else ErrorHeadConfig()
    head = ErrorHead(config, seed=seed)
    model = head.model
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    step, history = 0, []
    if ckpt.is_file():
        groups, meta = load_state(ckpt, required=("step", "config", "optimizer"))
        if meta["config"] != to_dict(config):
            raise InputError(f"training checkpoint {ckpt} is of another config ({meta['config']}); "
                             f"use another run folder")
        model.load_state_dict(groups["model"], strict=True)
        opt.load_state_dict(join_optimizer_state(groups["optimizer"], meta["optimizer"], opt.state_dict(), ckpt))
        step, history = int(meta["step"]), list(meta.get("history", []))
    inputs, labels = data["inputs"], data["labels"]
    n, side = len(inputs), labels.shape[-1]
    u = torch.from_numpy(np.array(_upsampler(config.resolution, side), dtype=np.float32))
    schedule = lambda s: lr * 0.5 * (1.0 + math.cos(math.pi * min(s, steps) / steps))  # noqa: E731
    model.train()
    t0, running = time.time(), []
    while step < steps:
        idx, ks = _batch_indices(n, batch, step, seed)
        x = np.stack([_dihedral(inputs[i], k) for i, k in zip(idx, ks)]).astype(np.float32)
        y = np.stack([_dihedral(labels[i], k) for i, k in zip(idx, ks)])
        logit = model(torch.from_numpy(x))[:, 0]
        full = u @ logit @ u.T
        target = torch.from_numpy((y == WRONG).astype(np.float32))
        weight = torch.from_numpy((y != IGNORE).astype(np.float32))
        loss = (F.binary_cross_entropy_with_logits(full, target, reduction="none") * weight).sum() \
            / weight.sum().clamp_min(1.0)
        for group in opt.param_groups:
            group["lr"] = schedule(step)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        running.append(float(loss.detach()))
        if step % checkpoint_every == 0 or step == steps:
            history.append([step, float(np.mean(running)), round(time.time() - t0, 1)])
            running = []
            tensors, part = split_optimizer_state(opt.state_dict())
            save_state(ckpt, {"model": model.state_dict(), "optimizer": tensors},
                       {"step": step, "config": to_dict(config), "optimizer": part, "history": history,
                        "seed": seed, "batch": batch, "lr": lr, "steps": steps})
            if progress:
                print(f"step {step}/{steps} loss {history[-1][1]:.4f} ({time.time() - t0:.0f} s)", flush=True)
    model.eval()
    head.card = {"training": {"steps": steps, "batch": batch, "lr": lr, "seed": seed, "history": history}}
    return head


# -- evaluation ------------------------------------------------------------------------------
def paired_scores(data: dict[str, np.ndarray], head: ErrorHead) -> list[dict[str, float]]:
    """Per snapshot of ``data``: AUROC / AP of the predictive entropy of its prediction and of
    the head, on the same unknown observable cells."""
    from genexplore.uncertainty.scores import uncertainty_scores
    from genexplore.uncertainty.signals import binary_entropy_bits

    out = []
    for x, y, p in zip(data["inputs"], data["labels"], data["probs"]):
        scored, wrong = y != IGNORE, y == WRONG
        h, w = y.shape
        u = _upsampler(head.config.resolution, max(h, w))
        err = (u @ head.logits(x[None].astype(np.float32))[0] @ u.T)[:h, :w]
        ent = binary_entropy_bits(p.astype(np.float64))
        a = uncertainty_scores(ent, wrong, scored)
        b = uncertainty_scores(err, wrong, scored)
        out.append({"predictive_auroc": a["auroc"], "predictive_ap": a["average_precision"],
                    "head_auroc": b["auroc"], "head_ap": b["average_precision"],
                    "n_wrong": a["n_wrong"], "n": a["n"]})
    return out


def _interval(values: np.ndarray, groups: np.ndarray, seed: int = 0, n_boot: int = 2000) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the mean of ``values``, resampling ``groups``."""
    ids = np.unique(groups)
    members = [np.flatnonzero(groups == g) for g in ids]
    rng = np.random.default_rng(seed)
    means = [values[np.concatenate([members[j] for j in rng.integers(0, len(ids), len(ids))])].mean()
             for _ in range(n_boot)]
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


def score_table(data: dict[str, np.ndarray], head: ErrorHead, levels: Sequence[float],
                level_of_row: np.ndarray) -> list[dict[str, Any]]:
    """Per level: mean AUROC / AP (95 % bootstrap over maps) of both signals and their paired
    difference, over the snapshots with both wrong and right cells."""
    scores = paired_scores(data, head)
    maps = data["rows"][:, 0]
    table = []
    for level in levels:
        sel = np.flatnonzero(np.isclose(level_of_row, level))
        sel = np.array([i for i in sel if not math.isnan(scores[i]["head_auroc"])], dtype=np.int64)
        row: dict[str, Any] = {"level": float(level), "snapshots": int(len(sel)),
                               "maps": int(len(np.unique(maps[sel])))}
        for key in ("predictive_auroc", "head_auroc", "predictive_ap", "head_ap"):
            v = np.array([scores[i][key] for i in sel])
            row[key] = float(v.mean())
            row[key + "_ci"] = _interval(v, maps[sel])
        for metric in ("auroc", "ap"):
            d = np.array([scores[i][f"head_{metric}"] - scores[i][f"predictive_{metric}"] for i in sel])
            row[f"diff_{metric}"] = float(d.mean())
            row[f"diff_{metric}_ci"] = _interval(d, maps[sel])
        table.append(row)
    return table


def time_per_map_ms(head: ErrorHead, shape: tuple[int, int] = (200, 200), repeats: int = 30) -> float:
    """Median wall time of one :meth:`ErrorHead.predict` on a map of ``shape`` (ms)."""
    rng = np.random.default_rng(0)
    cells = rng.choice(np.array([0, 1, 2], dtype=np.uint8), size=shape)
    p = rng.random(shape)
    head.predict(cells, p)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        head.predict(cells, p)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


# -- command line -----------------------------------------------------------------------------
def _examples(args: Any, path: str, split: str, levels: Sequence[float], n: int, cache: Path,
              seed: int) -> dict[str, np.ndarray]:
    from genexplore.core.fileio import atomic_path, read_npz
    from genexplore.datagen.store.reader import SnapshotStore
    from genexplore.predictors.registry import load_predictor

    if cache.is_file():  # built by an earlier run of the same folder
        arrays, _ = read_npz(cache, "error-head examples")
        return arrays
    store = SnapshotStore.open(path)
    rows = pick_rows(store, split, levels, n, seed)
    predictor = load_predictor(args.predictor)
    data = build_examples(store, split, rows, predictor, ErrorHeadConfig().resolution, progress=True)
    data["levels"] = store.levels(split)[rows[:, 2]]
    with atomic_path(cache) as tmp:
        np.savez(tmp, **data)
    return data


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Train an error head on a store's snapshots and score it on a held-out store."""
    import torch

    ap = argparse.ArgumentParser(prog="python -m genexplore.predictors.error_head", description=main.__doc__)
    ap.add_argument("--data", required=True, help="training snapshot store (zarr)")
    ap.add_argument("--split", default="train")
    ap.add_argument("--levels", default="0.1,0.2,0.3,0.4,0.5,0.6")
    ap.add_argument("--snapshots", type=int, default=6000)
    ap.add_argument("--test-data", default=None, help="held-out store to score on")
    ap.add_argument("--test-split", default="test")
    ap.add_argument("--test-levels", default="0.2,0.35,0.5")
    ap.add_argument("--test-snapshots", type=int, default=600)
    ap.add_argument("--predictor", default="lama")
    ap.add_argument("--run", required=True, help="run folder (examples, checkpoint, final/)")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    run = Path(args.run)
    run.mkdir(parents=True, exist_ok=True)
    levels = [float(v) for v in args.levels.split(",")]
    t0 = time.time()
    data = _examples(args, args.data, args.split, levels, args.snapshots, run / "train_examples.npz", args.seed)
    t_data = time.time() - t0
    t0 = time.time()
    head = train(run, data, steps=args.steps, batch=args.batch, lr=args.lr, seed=args.seed, progress=True)
    t_train = time.time() - t0
    result: dict[str, Any] = {"train_snapshots": int(len(data["inputs"])), "examples_s": round(t_data, 1),
                              "train_s": round(t_train, 1), "ms_per_map": round(time_per_map_ms(head), 2)}
    if args.test_data:
        test_levels = [float(v) for v in args.test_levels.split(",")]
        test = _examples(args, args.test_data, args.test_split, test_levels, args.test_snapshots,
                         run / "test_examples.npz", args.seed + 1)
        result["scores"] = score_table(test, head, test_levels, np.asarray(test["levels"]))
    head.save(run / "final", **head.card, data={"path": args.data, "split": args.split, "levels": levels,
                                                "snapshots": int(len(data["inputs"])),
                                                "predictor": args.predictor}, result=result)
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":  # pragma: no cover
    main()
