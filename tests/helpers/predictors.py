"""Tiny synthetic snapshot stores, tiny models of every predictor family, and a fake installed
plug-in.

The stores are written through the data set's own writer (``StoreWriter``), so they have the
real schema, but with 40 x 40 synthetic towns (random rectangles) and synthetic "observations"
(the truth seen inside random discs grown until a coverage level is reached) so they build in
well under a second.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, observable_mask

TINY_SHAPE = (40, 40)


def synthetic_town(rng: np.random.Generator, shape=TINY_SHAPE) -> tuple[np.ndarray, np.ndarray]:
    """``(truth uint8, labels int32)``: free ground with 3-6 rectangular buildings."""
    h, w = shape
    truth = np.full(shape, FREE, np.uint8)
    labels = np.zeros(shape, np.int32)
    for b in range(1, int(rng.integers(3, 7)) + 1):
        bh, bw = int(rng.integers(4, 10)), int(rng.integers(4, 10))
        r, c = int(rng.integers(0, h - bh)), int(rng.integers(0, w - bw))
        truth[r: r + bh, c: c + bw] = OCCUPIED
        labels[r: r + bh, c: c + bw] = b
    return truth, labels


def synthetic_snapshot(truth: np.ndarray, level: float, rng: np.random.Generator) -> np.ndarray:
    """The truth seen inside random discs, grown until ``level`` of the observable cells is known."""
    h, w = truth.shape
    obs_mask = observable_mask(truth)
    known = np.zeros(truth.shape, bool)
    rr, cc = np.mgrid[:h, :w]
    while (known & obs_mask).sum() < level * obs_mask.sum():
        r, c, rad = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(3, 7)
        known |= (rr - r) ** 2 + (cc - c) ** 2 <= rad**2
    return np.where(known, truth, UNKNOWN).astype(np.uint8)


def write_tiny_store(path: Path, *, seed: int = 0, splits=None) -> Path:
    """A store with ``splits`` = ``{name: (n_maps, n_rollouts, levels)}`` of 40 x 40 maps."""
    from genexplore.datagen.store import MapBlock, SplitLayout, StoreWriter

    splits = splits or {"train": (6, 2, (0.2, 0.5, 0.8)),
                        "test": (3, 2, (0.2, 0.35, 0.5, 0.65, 0.8))}
    layouts = [
        SplitLayout(name=name, n_maps=n, n_rollouts=r, levels=tuple(lv), shape=TINY_SHAPE,
                    resolution_m=0.5, split_key=i, map_seeds=np.arange(n, dtype=np.uint64))
        for i, (name, (n, r, lv)) in enumerate(splits.items())
    ]
    writer = StoreWriter.open_or_create(path, layouts, {"town_version": "synthetic-test",
                                                        "config": {"seed": seed}, "seed": seed})
    rng = np.random.default_rng(seed)
    for layout in layouts:
        for m in range(layout.n_maps):
            truth, labels = synthetic_town(rng)
            r, nl = layout.n_rollouts, len(layout.levels)
            snaps = np.zeros((r, nl, *TINY_SHAPE), np.uint8)
            for ro in range(r):
                for li, lv in enumerate(layout.levels):
                    snaps[ro, li] = synthetic_snapshot(truth, lv, rng)
            writer.write_map(layout.name, MapBlock(
                map_index=m, truth=truth, labels=labels, snapshots=snaps,
                coverage=np.tile(np.asarray(layout.levels, np.float32), (r, 1)),
                time_s=np.zeros((r, nl), np.float32), valid=np.ones((r, nl), bool)))
    return path


TINY_LAMA = dict(resolution=32, base_channels=4, n_downsample=2, n_blocks=1)
"""A LaMa config small enough to train a few steps in well under a second."""


# -- tiny members of every family (the interface tests and the conformance check use them) ---
SD_RES = 16
"""Side of the tiny SD-inpainting pipeline's images."""

TINY_FAMILIES = {
    "prior": dict(resolution=32),
    "lama": TINY_LAMA,
    "maskgit": dict(TINY_LAMA, patch_px=(8, 4)),
    "repaint": dict(resolution=16, max_scale=4.0, block_out_channels=(8, 16), norm_num_groups=4,
                    num_inference_steps=4, jump_length=2, jump_n_sample=2),
    "ldm": dict(resolution=16, max_scale=4.0, vae_block_out_channels=(8, 16),
                vae_norm_num_groups=4, unet_block_out_channels=(16, 32), unet_norm_num_groups=8,
                num_inference_steps=2),
    "sd": dict(resolution=SD_RES, max_scale=4.0, num_inference_steps=2, guidance_scale=1.0),
}
"""Per family: config fields for a model that predicts in milliseconds.  Every one accepts
maps up to 64 cells a side (``resolution x max_scale``)."""


def write_tiny_tokenizer(folder: Path) -> None:
    """A CLIP BPE vocabulary of single letters (plain and word-final) and one merge."""
    import json

    letters = [chr(c) for c in range(ord("a"), ord("z") + 1)]
    tokens = ["<|startoftext|>", "<|endoftext|>"] + letters + [f"{c}</w>" for c in letters]
    tokens.append("oc")
    folder.mkdir(parents=True)
    (folder / "vocab.json").write_text(json.dumps({t: i for i, t in enumerate(tokens)}))
    (folder / "merges.txt").write_text("#version: 0.2\no c\n")


def build_tiny_pipeline(folder: Path) -> Path:
    """A tiny random diffusers SD-inpainting pipeline folder, built from configs offline."""
    import torch
    from diffusers import (
        AutoencoderKL,
        PNDMScheduler,
        StableDiffusionInpaintPipeline,
        UNet2DConditionModel,
    )
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    torch.manual_seed(0)
    unet = UNet2DConditionModel(
        block_out_channels=(8, 16), layers_per_block=1, sample_size=SD_RES // 2, in_channels=9,
        out_channels=4, down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"),
        up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"), cross_attention_dim=16,
        norm_num_groups=4, attention_head_dim=2,
    )
    vae = AutoencoderKL(
        block_out_channels=(8, 16), in_channels=3, out_channels=3,
        down_block_types=("DownEncoderBlock2D",) * 2, up_block_types=("UpDecoderBlock2D",) * 2,
        latent_channels=4, norm_num_groups=4, sample_size=SD_RES,
    )
    text_encoder = CLIPTextModel(CLIPTextConfig(
        bos_token_id=0, eos_token_id=1, pad_token_id=1, hidden_size=16, intermediate_size=32,
        num_attention_heads=2, num_hidden_layers=1, vocab_size=64, max_position_embeddings=16,
        projection_dim=16,
    ))
    tok_dir = folder.parent / "tok"
    write_tiny_tokenizer(tok_dir)
    tokenizer = CLIPTokenizer(
        vocab_file=str(tok_dir / "vocab.json"), merges_file=str(tok_dir / "merges.txt"),
        model_max_length=16,
    )
    pipe = StableDiffusionInpaintPipeline(
        vae=vae, text_encoder=text_encoder, tokenizer=tokenizer, unet=unet,
        scheduler=PNDMScheduler(skip_prk_steps=True, steps_offset=1), safety_checker=None,
        feature_extractor=None, requires_safety_checker=False,
    )
    pipe.save_pretrained(folder)
    return folder


# -- a plug-in "installed" for one test -------------------------------------------------------
PLUGIN_TARGET = "genexplore.predictors.prior:PriorPredictor"
"""What the fake plug-in's entry point names: an importable class, so the plug-in loads."""


def install_fake_plugins(monkeypatch, plugins: dict[str, str] | None = None) -> list[str]:
    """Make the predictor registry find ``plugins`` (name -> ``"module:Class"``; default: one
    plug-in ``myprior``, the prior under another name) as entry points of installed
    distributions, read again on the next lookup.  ``monkeypatch`` gives the registry and
    ``importlib.metadata.entry_points`` back when the test ends.  Returns the list that records
    each entry-point group the registry asks for."""
    import importlib.metadata

    from genexplore.predictors import registry
    from tests.helpers.registries import scratch_registry

    plugins = {"myprior": PLUGIN_TARGET} if plugins is None else plugins
    scratch_registry(monkeypatch, registry.PREDICTORS, reread_entry_points=True)
    eps = [importlib.metadata.EntryPoint(name, target, registry.ENTRY_POINT_GROUP)
           for name, target in plugins.items()]
    asked: list[str] = []

    def entry_points(*, group):
        asked.append(group)
        return [ep for ep in eps if ep.group == group]

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    return asked


# -- a fake stochastic family with samples known in advance (the per-sample evaluation) ------
from genexplore.predictors.prior import PriorPredictor  # noqa: E402


class AllOrNothingPredictor(PriorPredictor):
    """Stochastic by its flag, with known samples: the even-numbered samples say every unknown
    cell is occupied (p = 1), the odd-numbered ones that every one is free (p = 0), whatever
    the generator.  So with K = 2 the mean is 0.5 on the unknown cells (thresholded: the
    prior's map), the two samples differ on every unknown cell, and sample 0 places every
    wholly unseen building.  ``calls`` counts its ``predict_many`` calls."""

    name = "allornothing"
    stochastic = True
    calls = 0

    def predict_many(self, observed, *, n_samples=1, generator=None):
        type(self).calls += 1
        out = super().predict_many(observed, n_samples=n_samples, generator=generator)
        cells = np.stack(self._checked_cells(observed, n_samples, generator))
        unknown = np.broadcast_to((cells == UNKNOWN)[:, None], out.shape).copy()
        unknown[:, 1::2] = False
        out[unknown] = 1.0
        return out


ALL_OR_NOTHING = {"allornothing": "tests.helpers.predictors:AllOrNothingPredictor"}
"""The plug-in map for :func:`install_fake_plugins` that installs :class:`AllOrNothingPredictor`."""
