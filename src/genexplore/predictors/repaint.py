"""RePaint: inpainting by resampling an unconditional pixel-space DDPM (Lugmayr et al. 2022).

The paper's second family.  A diffusers ``UNet2DModel`` is trained as an *unconditional*
denoiser of complete maps (:meth:`RePaintPredictor.training_loss`: the ``DDPMScheduler``
epsilon objective), so it never sees a mask in training, and inpainting happens only at
inference with diffusers' ``RePaintScheduler``: at every reverse step the known pixels are
replaced by a freshly noised copy of the observation, and every ``jump_length`` steps the chain
is pushed back up ``jump_length`` steps (``jump_n_sample`` times) so the generated part can
harmonise with the known part.  The paper runs 100 steps with jump length 10 and jump n sample
10 (910 UNet evaluations per map).

Image convention (shared with :mod:`genexplore.predictors.ldm`, helpers in
:mod:`genexplore.predictors.common`): the diffusion works on
``x = 2 * brightness - 1`` in ``[-1, 1]``: free +1, occupied -1, unknown 0.  The truth target
(occupancy probability ``p``) becomes ``x = 1 - 2 p``; the final sample maps back to
``p = clip((1 - x) / 2, 0, 1)``.

Mask convention trap: ``RePaintScheduler`` takes **1 = keep, 0 = inpaint**, the
opposite of genexplore's masks (1 = unknown); :func:`repaint_keep_mask` is the one place the
conversion happens.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from genexplore.core.config import check_bool, check_choice, check_int, check_range
from genexplore.predictors.common import (  # noqa: F401  (also importable from here, as before)
    BETA_SCHEDULES,
    batch_tensors,
    build_unet,
    check_resolution,
    check_unet_shape,
    image_to_signed,
    signed_to_probability,
    target_to_signed,
)
from genexplore.predictors.torch_base import TorchPredictor, torch_generator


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


@dataclass(frozen=True)
class RePaintConfig:
    """The DDPM's size and noise schedule, and the RePaint sampling settings.

    ``resolution``: square model side in pixels (a multiple of 8 and of the UNet's total
    downsampling); ``max_scale``: largest accepted map side as a multiple of ``resolution``
    (4 x 64 = 256 cells, so 200 x 200 maps fit); ``block_out_channels`` /
    ``layers_per_block`` / ``norm_num_groups`` / ``attention``: the UNet.  The default (16, 32,
    64, 128) is 2.7 M parameters and the size of the shipped checkpoint: a training step at
    batch 16 costs half of what a (32, 64, 128, 128) UNet (4.3 M) costs, which doubles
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
        check_int("num_train_timesteps", self.num_train_timesteps, 2, 10000)
        check_choice("beta_schedule", self.beta_schedule, BETA_SCHEDULES)
        check_int("num_inference_steps", self.num_inference_steps, 1, self.num_train_timesteps)
        check_int("jump_length", self.jump_length, 1, self.num_inference_steps)
        check_int("jump_n_sample", self.jump_n_sample, 1, 1000)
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
