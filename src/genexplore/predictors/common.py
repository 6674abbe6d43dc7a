"""Helpers shared by several predictor families (kept here so no family imports a sibling).

* :func:`check_resolution`: the two fields every predictor config has;
* :func:`check_unet_shape` / :func:`build_unet`: a diffusers ``UNet2DModel`` layout and its
  validation (the pixel-space RePaint DDPM and the latent UNet of ``ldm``);
* the diffusion image convention shared by ``repaint`` and ``ldm``: the diffusion works on
  ``x = 2 * brightness - 1`` in ``[-1, 1]`` (free +1, occupied -1, unknown 0); the truth
  target (occupancy probability ``p``) becomes ``x = 1 - 2 p`` and a sample maps back to
  ``p = clip((1 - x) / 2, 0, 1)`` (:func:`target_to_signed`, :func:`image_to_signed`,
  :func:`signed_to_probability`);
* :func:`batch_tensors`: the named tensors of a training batch, checked against the model.

Torch and diffusers are imported inside the functions that need them.
"""

from __future__ import annotations

from typing import Any

from genexplore.core.config import check_int, check_range
from genexplore.core.errors import InputError

BETA_SCHEDULES = ("linear", "scaled_linear", "squaredcos_cap_v2")


def check_resolution(resolution: int, max_scale: float) -> None:
    """Shared validation of the two fields every predictor config has."""
    side = check_int("resolution (pixels)", resolution, 8, 1024)
    if side % 8:
        raise InputError(
            f"resolution must be a multiple of 8 in [8, 1024] pixels, got {resolution!r}"
        )
    check_range("max_scale (largest map side / resolution)", max_scale, 1.0, 8.0)


def check_unet_shape(
    prefix: str,
    resolution: int,
    block_out_channels: tuple[int, ...],
    layers_per_block: int,
    norm_num_groups: int,
) -> None:
    """Validate a diffusers UNet/VAE block layout against the image side it runs at."""
    try:
        channels = tuple(block_out_channels)
    except TypeError:
        channels = ()
    if len(channels) < 2:
        raise InputError(
            f"{prefix}block_out_channels must be at least two positive integers, got "
            f"{block_out_channels!r}"
        )
    for c in channels:
        check_int(f"{prefix}block_out_channels entry", c, 1)
    check_int(f"{prefix}layers_per_block", layers_per_block, 1, 4)
    groups = check_int(f"{prefix}norm_num_groups", norm_num_groups, 1)
    if any(c % groups for c in channels):
        raise InputError(
            f"{prefix}norm_num_groups={norm_num_groups} must divide every entry of "
            f"{prefix}block_out_channels {channels}"
        )
    factor = 2 ** (len(channels) - 1)
    if resolution % factor:
        raise InputError(
            f"{prefix}block_out_channels {channels} downsample by {factor}, which must divide "
            f"the side {resolution}"
        )


def build_unet(
    *,
    sample_size: int,
    in_channels: int,
    out_channels: int,
    block_out_channels: tuple[int, ...],
    layers_per_block: int,
    norm_num_groups: int,
    attention: bool,
):
    """A diffusers ``UNet2DModel``; self-attention (if ``attention``) at the coarsest level."""
    from diffusers import UNet2DModel

    n = len(block_out_channels)
    down = ["DownBlock2D"] * (n - 1) + ["AttnDownBlock2D" if attention else "DownBlock2D"]
    up = ["AttnUpBlock2D" if attention else "UpBlock2D"] + ["UpBlock2D"] * (n - 1)
    return UNet2DModel(
        sample_size=sample_size,
        in_channels=in_channels,
        out_channels=out_channels,
        block_out_channels=tuple(block_out_channels),
        layers_per_block=layers_per_block,
        down_block_types=tuple(down),
        up_block_types=tuple(up),
        norm_num_groups=norm_num_groups,
        attention_head_dim=max(8, block_out_channels[-1] // 4),
    )


def target_to_signed(target):
    """Occupancy probability ``p`` -> diffusion image ``1 - 2 p`` (free +1, occupied -1)."""
    return 1.0 - 2.0 * target


def image_to_signed(image):
    """Encoded brightness (occupied 0, unknown 0.5, free 1) -> ``2 b - 1`` (unknown 0)."""
    return 2.0 * image - 1.0


def signed_to_probability(x):
    """Diffusion image in ``[-1, 1]`` -> occupancy probability ``clip((1 - x) / 2, 0, 1)``."""
    return ((1.0 - x) / 2.0).clamp(0.0, 1.0)


def batch_tensors(predictor: Any, batch: dict[str, Any], keys: tuple[str, ...]):
    """The named ``[B, 1, S, S]`` tensors of a training batch, on the predictor's device,
    checked against its resolution (a clear error instead of a shape mismatch deep inside).

    ``predictor`` is a :class:`~genexplore.predictors.torch_base.TorchPredictor`."""
    out = []
    s = predictor.resolution
    for key in keys:
        if key not in batch:
            raise InputError(f"{predictor.name} training batch has no {key!r} (has {sorted(batch)})")
        t = batch[key]
        if t.ndim != 4 or t.shape[1] != 1 or tuple(t.shape[-2:]) != (s, s):
            raise InputError(
                f"{predictor.name} training batch {key!r} has shape {tuple(t.shape)}, expected "
                f"[B, 1, {s}, {s}] (the model resolution)"
            )
        out.append(t.to(predictor.device, dtype=next(predictor.model.parameters()).dtype))
    return out
