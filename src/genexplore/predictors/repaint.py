"""RePaint: inpainting by resampling an unconditional pixel-space DDPM (Lugmayr et al. 2022).

The paper's second family.  A diffusers ``UNet2DModel`` is trained as an *unconditional*
denoiser of complete maps (:meth:`RePaintPredictor.training_loss`: the ``DDPMScheduler``
epsilon objective), so it never sees a mask in training, and inpainting happens only at
inference with diffusers' ``RePaintScheduler``: at every reverse step the known pixels are
replaced by a freshly noised copy of the observation, and every ``jump_length`` steps the chain
is pushed back up ``jump_length`` steps (``jump_n_sample`` times) so the generated part can
harmonise with the known part.  The paper runs 100 steps with jump length 10 and jump n sample
10 (910 UNet evaluations per map).

Image convention (shared with :mod:`genexplore.predictors.ldm`): the diffusion works on
``x = 2 * brightness - 1`` in ``[-1, 1]``: free +1, occupied -1, unknown 0.  The truth target
(occupancy probability ``p``) becomes ``x = 1 - 2 p``; the final sample maps back to
``p = clip((1 - x) / 2, 0, 1)``.

Mask convention trap (design.md): ``RePaintScheduler`` takes **1 = keep, 0 = inpaint**, the
opposite of genexplore's masks (1 = unknown); :func:`repaint_keep_mask` is the one place the
conversion happens.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from genexplore.config import check_bool, check_choice, check_positive, check_range
from genexplore.errors import InputError
from genexplore.predictors.prior import check_resolution
from genexplore.predictors.torch_base import TorchPredictor, torch_generator

BETA_SCHEDULES = ("linear", "scaled_linear", "squaredcos_cap_v2")


def check_unet_shape(
    prefix: str,
    resolution: int,
    block_out_channels: tuple[int, ...],
    layers_per_block: int,
    norm_num_groups: int,
) -> None:
    """Validate a diffusers UNet/VAE block layout against the image side it runs at."""
    channels = tuple(block_out_channels)
    if len(channels) < 2 or any(
        isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 1 for c in channels
    ):
        raise InputError(
            f"{prefix}block_out_channels must be at least two positive integers, got "
            f"{block_out_channels!r}"
        )
    if isinstance(layers_per_block, bool) or not isinstance(layers_per_block, (int, np.integer)):
        raise InputError(f"{prefix}layers_per_block must be an integer, got {layers_per_block!r}")
    check_range(f"{prefix}layers_per_block", layers_per_block, 1, 4)
    if any(c % norm_num_groups for c in channels):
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


def repaint_keep_mask(unknown_mask, image=None):
    """genexplore's mask (1 = unknown, to inpaint) -> RePaint's mask (1 = keep, 0 = inpaint).

    With ``image`` (the encoder's brightness, same shape), pixels darker than 0.5 are kept
    too: their known cells are mostly occupied, i.e. an observed wall (see
    ``RePaintConfig.keep_observed_walls``).  Pixels with no known cell are exactly 0.5.
    """
    keep = 1.0 - unknown_mask
    if image is not None:
        keep = keep.maximum((image < 0.5).to(keep.dtype))
    return keep


def batch_tensors(predictor: TorchPredictor, batch: dict[str, Any], keys: tuple[str, ...]):
    """The named ``[B, 1, S, S]`` tensors of a training batch, on the predictor's device,
    checked against its resolution (a clear error instead of a shape mismatch deep inside)."""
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


@dataclass(frozen=True)
class RePaintConfig:
    """The DDPM's size and noise schedule, and the RePaint sampling settings.

    ``resolution``: square model side in pixels (a multiple of 8 and of the UNet's total
    downsampling); ``max_scale``: largest accepted map side as a multiple of ``resolution``
    (4 x 64 = 256 cells, so 200 x 200 maps fit); ``block_out_channels`` /
    ``layers_per_block`` / ``norm_num_groups`` / ``attention``: the UNet.  The default (16, 32,
    64, 128) is 2.7 M parameters and the size of the shipped checkpoint: a training step at
    batch 16 costs half of what design.md's (32, 64, 128, 128) (4.3 M) costs, which doubles
    the steps a CPU training budget buys;
    ``num_train_timesteps`` / ``beta_schedule``: the DDPM noise schedule;
    ``num_inference_steps`` / ``jump_length`` / ``jump_n_sample`` / ``eta``: RePaint sampling
    (paper: 100 / 10 / 10; eta 0 is the deterministic DDIM-style update between jumps);
    ``keep_observed_walls``: also keep (not inpaint) every pixel whose known cells are mostly
    occupied (input brightness below 0.5), even where unknown cells cover more than half of
    its footprint.  At 64 px a pixel spans about three cells of a 200-cell map, so a one-cell
    observed wall with the unseen interior behind it falls under the encoder's mask rule and
    RePaint (which, unlike lama and ldm, never sees the masked pixels' gray values) would
    otherwise throw the wall away.
    """

    resolution: int = 64
    max_scale: float = 4.0
    block_out_channels: tuple[int, ...] = (16, 32, 64, 128)
    layers_per_block: int = 1
    norm_num_groups: int = 8
    attention: bool = True
    num_train_timesteps: int = 1000
    beta_schedule: str = "linear"
    num_inference_steps: int = 100
    jump_length: int = 10
    jump_n_sample: int = 10
    eta: float = 0.0
    keep_observed_walls: bool = True

    def __post_init__(self) -> None:
        check_resolution(self.resolution, self.max_scale)
        check_bool("keep_observed_walls", self.keep_observed_walls)
        check_unet_shape(
            "", self.resolution, self.block_out_channels, self.layers_per_block,
            self.norm_num_groups,
        )
        check_range("num_train_timesteps", self.num_train_timesteps, 2, 10000)
        check_choice("beta_schedule", self.beta_schedule, BETA_SCHEDULES)
        check_range("num_inference_steps", self.num_inference_steps, 1, self.num_train_timesteps)
        check_range("jump_length", self.jump_length, 1, self.num_inference_steps)
        check_positive("jump_n_sample", self.jump_n_sample)
        check_range("eta", self.eta, 0.0, 1.0)


class RePaintPredictor(TorchPredictor):
    """Unconditional DDPM + RePaint resampling; ``n_samples`` chains run as one batch."""

    name = "repaint"
    config_class = RePaintConfig
    stochastic = True

    def build_model(self):
        from diffusers import DDPMScheduler

        cfg = self.config
        self.train_scheduler = DDPMScheduler(
            num_train_timesteps=cfg.num_train_timesteps, beta_schedule=cfg.beta_schedule,
            prediction_type="epsilon", clip_sample=True,
        )
        return build_unet(
            sample_size=cfg.resolution,
            in_channels=1,
            out_channels=1,
            block_out_channels=cfg.block_out_channels,
            layers_per_block=cfg.layers_per_block,
            norm_num_groups=cfg.norm_num_groups,
            attention=cfg.attention,
        )

    def training_loss(self, batch: dict[str, Any], generator: Any = None):
        """DDPM epsilon-prediction MSE on the complete truth maps (no mask: RePaint trains
        unconditionally); ``batch["target"]`` is the occupancy probability ``[B, 1, S, S]``."""
        import torch
        import torch.nn.functional as F
        from diffusers.utils.torch_utils import randn_tensor

        (target,) = batch_tensors(self, batch, ("target",))
        g = torch_generator(generator)
        x0 = target_to_signed(target)
        noise = randn_tensor(x0.shape, generator=g, device=x0.device, dtype=x0.dtype)
        t = torch.randint(0, self.config.num_train_timesteps, (x0.shape[0],), generator=g)
        t = t.to(x0.device)
        noisy = self.train_scheduler.add_noise(x0, noise, t)
        pred = self.model(noisy, t).sample
        return F.mse_loss(pred.float(), noise.float())

    def make_scheduler(self):
        """A fresh ``RePaintScheduler`` with this config's schedule and jumps set."""
        from diffusers import RePaintScheduler

        cfg = self.config
        sched = RePaintScheduler(
            num_train_timesteps=cfg.num_train_timesteps, beta_schedule=cfg.beta_schedule,
            eta=cfg.eta, clip_sample=True,
        )
        sched.set_timesteps(
            cfg.num_inference_steps, jump_length=cfg.jump_length,
            jump_n_sample=cfg.jump_n_sample, device=self.device,
        )
        return sched

    def n_unet_evaluations(self) -> int:
        """UNet forwards per call (one batched forward each): 910 for 100 steps, jumps 10/10."""
        sched = self.make_scheduler()
        ts = sched.timesteps.tolist()
        last = ts[0] + 1
        count = 0
        for t in ts:
            count += t < last
            last = t
        return count

    def _inpaint(
        self, images: np.ndarray, masks: np.ndarray, n_samples: int, generator: Any
    ) -> np.ndarray:
        import torch
        from diffusers.utils.torch_utils import randn_tensor

        g = torch_generator(generator)
        b, s = images.shape[0], images.shape[-1]
        original = image_to_signed(self.to_tensor(images)[:, None])
        keep = repaint_keep_mask(
            self.to_tensor(masks)[:, None],
            self.to_tensor(images)[:, None] if self.config.keep_observed_walls else None,
        )
        original = original.repeat_interleave(n_samples, dim=0)
        keep = keep.repeat_interleave(n_samples, dim=0)
        sched = self.make_scheduler()
        with torch.inference_mode():
            x = randn_tensor(original.shape, generator=g, device=original.device)
            t_last = int(sched.timesteps[0]) + 1
            for t in sched.timesteps.tolist():
                if t < t_last:
                    eps = self.model(x, t).sample
                    x = sched.step(eps, t, x, original, keep, g).prev_sample
                else:
                    x = sched.undo_step(x, t_last, g)
                t_last = t
            prob = signed_to_probability(x)
        return prob.reshape(b, n_samples, s, s).cpu().numpy().astype(np.float32)
