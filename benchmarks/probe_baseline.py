"""An early throwaway probe network, rebuilt on our data: a like-for-like baseline for lama.

Early in the project, before this package existed, a quick probe was trained on this machine
(its own town generator, a 2.56 M-parameter LaMa-like net of dilated residual blocks at
128 x 128, BCE on unknown cells, bf16, batch 8, 5,333 steps) and scored an occupied-cell IoU
among unknown cells of .27/.42/.55/.65/.78 at 20-80 % coverage.  Its
towns are not ours (it hides about twice as much building per unknown cell), so those figures
do not say how lama compares with that recipe on *our* task.  This script answers that: it
rebuilds the probe's network and loss as a predictor plug-in (``register_predictor``), trains
it with the project's trainer on the project's store and scores it with the project's
evaluation, on the same test snapshots as lama.

The network (what the one-line description kept of the probe says; the unstated details are chosen here and listed):
a 7x7 stem to 32 channels at 128 x 128, three stride-2 convolutions to 128 channels at
16 x 16, seven residual blocks of two 3x3 convolutions with dilations 1, 2, 4, 8, 1, 2, 4
(GroupNorm, ReLU), three transposed convolutions back to 128 x 128 and a 3x3 head that also
sees the input: 2.55 M parameters (the probe had 2.56 M).  Loss: BCE with logits on the unknown pixels only.  No
Fourier convolutions: that is the difference from lama.

    python benchmarks/probe_baseline.py train --data /work/data/train_big.zarr --out runs/probe
    python benchmarks/probe_baseline.py evaluate --data /work/data/test.zarr \
        --models runs/probe/final,lama --out runs/eval_probe --max-per-level 100
    python benchmarks/probe_baseline.py compare --data /work/data/test.zarr \
        --models lama,runs/probe/final --max-per-level 100

``train`` resumes from ``OUT/checkpoint.safetensors`` when rerun (the project trainer); ``evaluate``
writes the same tables, CSV and figure as ``genexplore predictor evaluate`` (with ``prior``
first); ``compare`` prints occupied IoU per level with map-bootstrap intervals and paired
differences.  A checkpoint of the plug-in loads only in a process that has imported this
module (``genexplore predictor evaluate`` does not know the name ``probe``), hence the
script's own ``evaluate``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from genexplore.core.config import check_choice
from genexplore.predictors.lama import LamaPredictor
from genexplore.predictors.prior import check_resolution
from genexplore.predictors.registry import register_predictor

NAME = "probe"


@dataclass(frozen=True)
class ProbeConfig:
    """``resolution``/``max_scale`` as every predictor; ``base_channels`` after the stem
    (three stride-2 downsamplings take it to 2x, 4x and 4x: a ``4 * base_channels``
    bottleneck); ``dilations`` of the residual blocks; ``inference_dtype`` ``"float32"`` or
    ``"bfloat16"``."""

    resolution: int = 128
    max_scale: float = 2.0
    base_channels: int = 32
    dilations: tuple[int, ...] = (1, 2, 4, 8, 1, 2, 4)
    inference_dtype: str = "float32"

    def __post_init__(self) -> None:
        check_resolution(self.resolution, self.max_scale)  # a multiple of 8: three halvings
        if not isinstance(self.base_channels, int) or self.base_channels < 8 or self.base_channels % 8:
            raise ValueError(f"base_channels must be a multiple of 8, got {self.base_channels!r}")
        object.__setattr__(self, "dilations", tuple(int(d) for d in self.dilations))
        if not self.dilations or any(d < 1 for d in self.dilations):
            raise ValueError(f"dilations must be positive integers, got {self.dilations!r}")
        check_choice("inference_dtype", self.inference_dtype, ("float32", "bfloat16"))


def build_network(config: ProbeConfig):
    import torch
    from torch import nn

    def norm(ch: int) -> nn.Module:
        return nn.GroupNorm(8, ch)

    class Block(nn.Module):
        def __init__(self, ch: int, dilation: int) -> None:
            super().__init__()
            self.body = nn.Sequential(
                nn.Conv2d(ch, ch, 3, padding=dilation, dilation=dilation, bias=False), norm(ch),
                nn.ReLU(inplace=True),
                nn.Conv2d(ch, ch, 3, padding=dilation, dilation=dilation, bias=False), norm(ch),
            )
            self.act = nn.ReLU(inplace=True)

        def forward(self, x):
            return self.act(x + self.body(x))

    class ProbeNet(nn.Module):
        def __init__(self, cfg: ProbeConfig) -> None:
            super().__init__()
            c = cfg.base_channels
            self.stem = nn.Sequential(nn.Conv2d(2, c, 7, padding=3, bias=False), norm(c),
                                      nn.ReLU(inplace=True))
            down, up = [], []
            for i in range(3):
                a, b = c * 2 ** i, c * 2 ** min(i + 1, 2)
                down += [nn.Conv2d(a, b, 3, stride=2, padding=1, bias=False), norm(b),
                         nn.ReLU(inplace=True)]
            self.down = nn.Sequential(*down)
            bottleneck = c * 4
            self.blocks = nn.Sequential(*(Block(bottleneck, d) for d in cfg.dilations))
            for a, b in ((bottleneck, bottleneck), (bottleneck, 2 * c), (2 * c, c)):
                up += [nn.ConvTranspose2d(a, b, 3, stride=2, padding=1, output_padding=1, bias=False),
                       norm(b),
                       nn.ReLU(inplace=True)]
            self.up = nn.Sequential(*up)
            self.head = nn.Conv2d(c + 2, 1, 3, padding=1)

        def forward(self, image, mask):
            x = torch.cat([2.0 * image - 1.0, mask], dim=1)
            h = self.up(self.blocks(self.down(self.stem(x))))
            return self.head(torch.cat([h, x.to(h.dtype)], dim=1))

    return ProbeNet(config)


class ProbePredictor(LamaPredictor):
    """The probe: lama's interface and inference, its own network and loss."""

    name = NAME
    config_class = ProbeConfig

    def build_model(self):
        return build_network(self.config)

    def training_loss(self, batch: dict[str, Any], generator: Any = None):
        import torch.nn.functional as F

        logits = self.forward_logits(batch["image"], batch["mask"])
        mask = batch["mask"]
        bce = F.binary_cross_entropy_with_logits(logits, batch["target"], reduction="none")
        loss = (bce * mask).sum() / mask.sum().clamp_min(1.0)
        return loss, {"bce": float(loss.detach())}


register_predictor(NAME, f"{__name__}:ProbePredictor")


def pooled_iou(counts: np.ndarray) -> np.ndarray:
    """IoU from ``[..., maps, 3]`` counts (tp, fp, fn) summed over maps; NaN where the union is 0."""
    s = counts.sum(axis=-2)
    union = s[..., 0] + s[..., 1] + s[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, s[..., 0] / np.where(union > 0, union, 1), np.nan)


def paired_map_bootstrap(per_map: np.ndarray, n_boot: int, rng: np.random.Generator) -> dict:
    """Point IoU, 95 % intervals and paired differences to model 0 from per-map counts.

    ``per_map``: ``[models, maps, 3]`` (tp, fp, fn among unknown cells, summed over each map's
    snapshots).  Each resample draws maps with replacement, the *same* maps for every model,
    and pools their counts; the differences are taken within each resample.
    """
    if n_boot < 1:
        raise ValueError(f"n_boot must be a positive integer, got {n_boot!r}")
    n_maps = per_map.shape[1]
    point = pooled_iou(per_map)
    draws = rng.integers(0, n_maps, size=(n_boot, n_maps))
    boot = np.stack([pooled_iou(per_map[:, d]) for d in draws])  # [n_boot, models]
    diff = boot[:, 1:] - boot[:, :1]
    return {"point": point, "lo": np.nanpercentile(boot, 2.5, axis=0),
            "hi": np.nanpercentile(boot, 97.5, axis=0),
            "diff": point[1:] - point[0], "diff_lo": np.nanpercentile(diff, 2.5, axis=0),
            "diff_hi": np.nanpercentile(diff, 97.5, axis=0)}


def _fmt(x: float, sign: str = "") -> str:
    return "n/a" if np.isnan(x) else f"{x:{sign}.3f}"


def compare(data: str, models: list[str], *, max_per_level: int = 100, n_boot: int = 2000,
            seed: int = 0, threads: int = 1) -> str:
    """Occupied IoU among unknown cells per level for ``models`` on the same test snapshots,
    with 95 % intervals from a bootstrap over *maps* (snapshots of one map move together),
    paired, so the interval of the difference to the first model is that of the difference."""
    import torch

    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors.data import iter_rows
    from genexplore.predictors.evaluate import DEFAULT_LEVELS, select_rows
    from genexplore.predictors.registry import load_predictor
    from genexplore.world.metrics import prediction_metrics

    if not models:
        raise ValueError("compare needs at least one model")
    if not isinstance(max_per_level, int) or max_per_level < 1:
        raise ValueError(f"max_per_level must be a positive integer, got {max_per_level!r}")
    if not isinstance(n_boot, int) or n_boot < 1:
        raise ValueError(f"bootstrap must be a positive integer, got {n_boot!r}")
    store = SnapshotStore.open(data)
    if "test" not in store.splits:
        raise ValueError(f"dataset store {store.path} has no split 'test'")
    torch.set_num_threads(threads)
    preds = [load_predictor(m) for m in models]
    rng = np.random.default_rng(seed)
    lines = [f"Occupied IoU among unknown cells on `{store.path}` split `test`, at most "
             f"{max_per_level} snapshots per level; [95 % interval, {n_boot} bootstrap "
             "resamples of the maps those snapshots come from]; differences to the first "
             "model are paired.", "",
             "| level | " + " | ".join(models) + " | " + " | ".join(
                 f"{m} - {models[0]}" for m in models[1:]) + " |",
             "| --- |" + " --- |" * (2 * len(models) - 1)]
    for lv in DEFAULT_LEVELS:
        rows = select_rows(store, "test", lv, max_per_level, seed)
        if not len(rows):
            cells = ["n/a"] * (2 * len(models) - 1)
            lines.append(f"| {int(round(lv * 100))} % | " + " | ".join(cells) + " |")
            continue
        counts = np.zeros((len(models), len(rows), 3))  # tp, fp, fn among unknown cells
        map_of = np.zeros(len(rows), int)
        i = 0
        for part, snaps, truths in iter_rows(store, "test", rows):
            for (m, ro, li), snap, truth in zip(part, snaps, truths):
                map_of[i] = int(m)
                for j, p in enumerate(preds):  # seeded as evaluate() seeds its predictions
                    gen = np.random.default_rng(np.random.SeedSequence([seed, j, m, ro, li]))
                    r = prediction_metrics(p.predict(snap, generator=gen), snap, truth)
                    counts[j, i] = r["tp_unknown"], r["fp_unknown"], r["fn_unknown"]
                i += 1
        maps, inverse = np.unique(map_of, return_inverse=True)
        per_map = np.zeros((len(models), len(maps), 3))
        np.add.at(per_map, (slice(None), inverse), counts)
        b = paired_map_bootstrap(per_map, n_boot, rng)
        cells = [f"{_fmt(b['point'][j])} [{_fmt(b['lo'][j])}, {_fmt(b['hi'][j])}]"
                 for j in range(len(models))]
        cells += [f"{_fmt(b['diff'][j], '+')} [{_fmt(b['diff_lo'][j], '+')}, "
                  f"{_fmt(b['diff_hi'][j], '+')}]" for j in range(len(models) - 1)]
        cells[0] += f" ({len(maps)} maps)"
        lines.append(f"| {int(round(lv * 100))} % | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    tr = sub.add_parser("train", help="train the probe (resumes from OUT/checkpoint.safetensors)")
    tr.add_argument("--data", required=True)
    tr.add_argument("--out", required=True)
    tr.add_argument("--steps", type=int, default=5333)
    tr.add_argument("--batch-size", type=int, default=8)
    tr.add_argument("--lr", type=float, default=1e-3)
    tr.add_argument("--threads", type=int, default=1)
    tr.add_argument("--seed", type=int, default=0)
    ev = sub.add_parser("evaluate", help="evaluate probe checkpoints beside shipped models")
    ev.add_argument("--data", required=True)
    ev.add_argument("--models", required=True, help="comma-separated names or folders")
    ev.add_argument("--out", required=True)
    ev.add_argument("--max-per-level", type=int, default=100)
    ev.add_argument("--threads", type=int, default=1)
    co = sub.add_parser("compare", help="IoU per level with map-bootstrap intervals, paired")
    co.add_argument("--data", required=True)
    co.add_argument("--models", required=True, help="comma-separated names or folders")
    co.add_argument("--max-per-level", type=int, default=100)
    co.add_argument("--bootstrap", type=int, default=2000)
    co.add_argument("--out", help="also write the table to this Markdown file")
    args = parser.parse_args(argv)
    from genexplore.cli import _USER_ERRORS

    try:
        if args.command == "train":
            from genexplore.predictors.train import TrainConfig, train

            cfg = TrainConfig(steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                              warmup_steps=100, lr_schedule="cosine", bf16=True,
                              threads=args.threads, seed=args.seed, progress=False)
            result = train(NAME, args.data, args.out, cfg)
            print(f"trained {NAME}: {result}")
        elif args.command == "compare":
            from genexplore.core.fileio import atomic_write_text

            table = compare(args.data, [m for m in args.models.split(",") if m],
                            max_per_level=args.max_per_level, n_boot=args.bootstrap)
            if args.out:
                atomic_write_text(args.out, table)
            print(table)
        else:
            from genexplore.predictors.evaluate import evaluate

            models = ["prior", *[m for m in args.models.split(",") if m and m != "prior"]]
            res = evaluate(args.data, models, args.out, max_per_level=args.max_per_level,
                           n_threads=args.threads, progress=False)
            print(res.markdown_path.read_text())
    except _USER_ERRORS as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"error: {msg}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
