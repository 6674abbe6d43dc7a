"""Latent diffusion inpainting in the manner of Stable Diffusion inpainting, trained from scratch.

The paper fine-tunes Stable Diffusion inpainting (:mod:`genexplore.predictors.sd`); this family
is the same architecture at a size a 2-core CPU can train and sample: K = 4 samples of a
200 x 200 map in about one second of CPU time at the default 20 DPM-Solver++ steps
(``benchmarks/bench_diffusion.py``; 64 x 64 images, 4 x 16 x 16 latents, 0.9 M VAE and
4.4 M UNet parameters).

Parts (one ``torch.nn.ModuleDict``, saved as one ``model.safetensors``):

* ``vae``: a diffusers ``AutoencoderKL`` for one-channel occupancy images ``x = 2 b - 1``
  (free +1, occupied -1, unknown 0; :mod:`genexplore.predictors.common`), downsampling by
  ``2 ** (len(vae_block_out_channels) - 1)``: 64 x 64 -> 4 x 16 x 16 by default;
* ``unet``: a diffusers ``UNet2DModel`` whose input is SD-inpainting's concatenation
  ``[noisy latent (4), mask at latent size (1), latent of the masked image (4)]`` = 9 channels.
  The mask is area-averaged to latent size (the fraction of unknown pixels), not sampled by
  nearest neighbour, so thin known regions are not lost;
* ``latent_scale_micro``: a buffer, the factor that brings truth latents to unit variance
  (SD's 0.18215), measured on the first batch of the ``unet`` stage and stored with the
  weights, in integer millionths so that the trainer's weight averaging (EMA) copies it
  instead of averaging it with its unmeasured initial value.

Training runs in two stages through the generic trainer (:meth:`training_stages`; the trainer
selects one with ``TrainConfig(stage=...)``):

1. ``stage="vae"``: L1 reconstruction of the truth maps *and* of the observed images (the
   encoder must also embed the gray unknown region of the masked image), plus
   ``vae_kl_weight`` x the KL of the posterior to N(0, I);
2. ``stage="unet"``: the VAE frozen, the diffusion objective (``prediction_type`` epsilon or
   v) on latents of the truth, conditioned on the batch's in-domain observation mask and on
   the latent of the observed image.

:meth:`LatentDiffusionPredictor.trainable_parameters` yields only the stage's part, so the
optimizer never touches the other; stage ``unet`` starts from the stage-``vae`` weights
(``train(..., init_from=<vae run>/final)``)::

    genexplore predictor train --model ldm --stage vae  --data /work/data/train.zarr --out runs/ldm-vae
    genexplore predictor train --model ldm --stage unet --data /work/data/train.zarr --out runs/ldm-unet \
        --init-from runs/ldm-vae/final

Sampling is few-step: DPM-Solver++ (default, 20 steps) or DDIM; the ``n_samples`` chains of
every map run as one batch, each from its own initial noise, and the decoded image maps back
to occupancy probability ``clip((1 - x) / 2, 0, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from genexplore.core.config import check_choice, check_int, check_positive, check_range
from genexplore.predictors.backends import BACKENDS
from genexplore.predictors.common import (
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

STAGES = ("vae", "unet")
PREDICTION_TYPES = ("epsilon", "v_prediction")
SAMPLERS = ("dpm", "ddim")


@dataclass(frozen=True)
class LatentDiffusionConfig:
    """Sizes of the autoencoder and the latent UNet, the noise schedule and sampling.

    ``resolution``: square image side in pixels; ``max_scale``: largest accepted map side as a
    multiple of ``resolution`` (4 x 64 = 256 cells); ``latent_channels``: channels of the VAE
    latent (SD: 4); ``vae_*``: the ``AutoencoderKL`` blocks (their count fixes the
    downsampling factor); ``unet_*``: the latent ``UNet2DModel``; ``num_train_timesteps`` /
    ``beta_schedule`` / ``beta_start`` / ``beta_end``: the noise schedule (SD's scaled-linear
    0.00085 .. 0.012 by default); ``prediction_type``: ``"epsilon"`` or ``"v_prediction"``;
    ``sampler``: ``"dpm"`` (DPM-Solver++ multistep) or ``"ddim"``; ``num_inference_steps``:
    sampling steps; ``vae_kl_weight``: weight of the KL term in stage ``vae``.
    """

    resolution: int = 64
    max_scale: float = 4.0
    latent_channels: int = 4
    vae_block_out_channels: tuple[int, ...] = (32, 64, 64)
    vae_layers_per_block: int = 1
    vae_norm_num_groups: int = 16
    unet_block_out_channels: tuple[int, ...] = (64, 128, 128)
    unet_layers_per_block: int = 1
    unet_norm_num_groups: int = 32
    unet_attention: bool = True
    num_train_timesteps: int = 1000
    beta_schedule: str = "scaled_linear"
    beta_start: float = 0.00085
    beta_end: float = 0.012
    prediction_type: str = "epsilon"
    sampler: str = "dpm"
    num_inference_steps: int = 20
    vae_kl_weight: float = 1e-6

    def __post_init__(self) -> None:
        check_resolution(self.resolution, self.max_scale)
        check_int("latent_channels", self.latent_channels, 1, 16)
        check_unet_shape(
            "vae_", self.resolution, self.vae_block_out_channels, self.vae_layers_per_block,
            self.vae_norm_num_groups,
        )
        check_unet_shape(
            "unet_", self.latent_size, self.unet_block_out_channels, self.unet_layers_per_block,
            self.unet_norm_num_groups,
        )
        check_int("num_train_timesteps", self.num_train_timesteps, 2, 10000)
        check_choice("beta_schedule", self.beta_schedule, BETA_SCHEDULES)
        check_positive("beta_start", self.beta_start)
        check_range("beta_end", self.beta_end, self.beta_start, 0.999)
        check_choice("prediction_type", self.prediction_type, PREDICTION_TYPES)
        check_choice("sampler", self.sampler, SAMPLERS)
        check_int("num_inference_steps", self.num_inference_steps, 1, self.num_train_timesteps)
        check_positive("vae_kl_weight", self.vae_kl_weight, allow_zero=True)

    @property
    def latent_size(self) -> int:
        """Side of the latent: ``resolution / 2 ** (len(vae_block_out_channels) - 1)``."""
        return self.resolution // 2 ** (len(self.vae_block_out_channels) - 1)


def _decoder(vae):
    """A module whose forward is ``vae.decode(z)`` (the part an exported backend converts)."""
    import torch

    class Decoder(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.vae = vae

        def forward(self, z):
            return self.vae.decode(z).sample

    out = Decoder()
    out.training = False  # the wrapper only: eval() would walk every submodule on each call
    return out


def _unet_sample(unet):
    """A module whose forward is ``unet(x, t).sample`` (a tensor, so that it can be traced)."""
    import torch

    class Sample(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.unet = unet

        def forward(self, x, t):
            return self.unet(x, t, return_dict=False)[0]

    out = Sample()
    out.training = False  # as in _decoder
    return out


class LatentDiffusionPredictor(TorchPredictor):
    """SD-inpainting-style latent diffusion (9-channel UNet input) with a small own VAE."""

    name = "ldm"
    backends = BACKENDS
    config_class = LatentDiffusionConfig
    stochastic = True

    def build_model(self):
        import torch
        from diffusers import AutoencoderKL, DDPMScheduler

        cfg = self.config
        n_vae = len(cfg.vae_block_out_channels)
        vae = AutoencoderKL(
            in_channels=1,
            out_channels=1,
            down_block_types=("DownEncoderBlock2D",) * n_vae,
            up_block_types=("UpDecoderBlock2D",) * n_vae,
            block_out_channels=tuple(cfg.vae_block_out_channels),
            layers_per_block=cfg.vae_layers_per_block,
            latent_channels=cfg.latent_channels,
            norm_num_groups=cfg.vae_norm_num_groups,
            sample_size=cfg.resolution,
            mid_block_add_attention=False,
        )
        unet = build_unet(
            sample_size=cfg.latent_size,
            in_channels=2 * cfg.latent_channels + 1,
            out_channels=cfg.latent_channels,
            block_out_channels=cfg.unet_block_out_channels,
            layers_per_block=cfg.unet_layers_per_block,
            norm_num_groups=cfg.unet_norm_num_groups,
            attention=cfg.unet_attention,
        )
        model = torch.nn.ModuleDict({"vae": vae, "unet": unet})
        # 0 = not measured yet (set on the first stage-"unet" batch).
        model.register_buffer("latent_scale_micro", torch.zeros((), dtype=torch.int64))
        self.train_scheduler = DDPMScheduler(**self._schedule_kwargs())
        return model

    def _schedule_kwargs(self) -> dict[str, Any]:
        cfg = self.config
        return dict(
            num_train_timesteps=cfg.num_train_timesteps, beta_schedule=cfg.beta_schedule,
            beta_start=cfg.beta_start, beta_end=cfg.beta_end,
            prediction_type=cfg.prediction_type,
        )

    # -- stages -----------------------------------------------------------------------------
    def training_stages(self) -> tuple[str, ...]:
        return STAGES

    def trainable_parameters(self):
        """The current stage's part: the VAE's parameters in ``vae``, the UNet's in ``unet``."""
        return list(self.model[self.training_stage].parameters())

    def training_card(self) -> dict[str, Any]:
        return {
            "parameters": self.n_parameters(),
            "parameters_vae": int(sum(p.numel() for p in self.model["vae"].parameters())),
            "parameters_unet": int(sum(p.numel() for p in self.model["unet"].parameters())),
            "latent_scale": self.scale,
        }

    @property
    def scale(self) -> float:
        """Latent scaling factor (1.0 until the ``unet`` stage has measured it)."""
        micro = int(self.model.latent_scale_micro)
        return micro * 1e-6 if micro > 0 else 1.0

    # -- training ---------------------------------------------------------------------------
    def training_loss(self, batch: dict[str, Any], generator: Any = None):
        """Loss of the current training stage (see the module docstring); ``batch`` as in
        :mod:`genexplore.predictors.data` (``image``, ``mask``, ``target``)."""
        g = torch_generator(generator)
        target, image, mask = batch_tensors(self, batch, ("target", "image", "mask"))
        if self.training_stage == "vae":
            return self._vae_loss(target, image, g)
        return self._unet_loss(target, image, mask, g)

    def _vae_loss(self, target, image, g):
        import torch
        import torch.nn.functional as F

        # a VAE that changes invalidates the latent scale measured for the old one: the next
        # stage-"unet" batch measures it again
        if int(self.model.latent_scale_micro) != 0:
            self.model.latent_scale_micro.zero_()
        x = torch.cat([target_to_signed(target), image_to_signed(image)])
        posterior = self.model["vae"].encode(x).latent_dist
        recon = self.model["vae"].decode(posterior.sample(generator=g)).sample
        kl = posterior.kl().mean()
        return F.l1_loss(recon.float(), x.float()) + self.config.vae_kl_weight * kl

    def _unet_loss(self, target, image, mask, g):
        import torch
        import torch.nn.functional as F
        from diffusers.utils.torch_utils import randn_tensor

        vae = self.model["vae"]
        with torch.no_grad():
            z0 = vae.encode(target_to_signed(target)).latent_dist.sample(generator=g)
            if int(self.model.latent_scale_micro) <= 0:
                scale = 1.0 / float(z0.float().std().clamp_min(1e-6))
                self.model.latent_scale_micro.fill_(max(1, round(scale * 1e6)))
            z0 = z0 * self.scale
            cond = self._condition(image, mask)
        noise = randn_tensor(z0.shape, generator=g, device=z0.device, dtype=z0.dtype)
        t = torch.randint(0, self.config.num_train_timesteps, (z0.shape[0],), generator=g)
        t = t.to(z0.device)
        noisy = self.train_scheduler.add_noise(z0, noise, t)
        pred = self.model["unet"](torch.cat([noisy, cond], dim=1), t).sample
        if self.config.prediction_type == "epsilon":
            goal = noise
        else:
            goal = self.train_scheduler.get_velocity(z0, noise, t)
        return F.mse_loss(pred.float(), goal.float())

    def _condition(self, image, mask):
        """SD-inpainting's conditioning channels: ``[mask at latent size, latent of the
        masked image]`` (the unknown region is already 0 = gray in the signed image)."""
        import torch
        import torch.nn.functional as F

        latent_mask = F.adaptive_avg_pool2d(mask, self.config.latent_size)
        masked = self.model["vae"].encode(image_to_signed(image)).latent_dist.mode()
        return torch.cat([latent_mask, masked * self.scale], dim=1)

    # -- sampling ---------------------------------------------------------------------------
    def make_scheduler(self):
        """A fresh sampling scheduler (DPM-Solver++ or DDIM) with its timesteps set."""
        from diffusers import DDIMScheduler, DPMSolverMultistepScheduler

        kwargs = self._schedule_kwargs()
        if self.config.sampler == "dpm":
            sched = DPMSolverMultistepScheduler(algorithm_type="dpmsolver++", **kwargs)
        else:
            sched = DDIMScheduler(clip_sample=False, set_alpha_to_one=False, steps_offset=1, **kwargs)
        sched.set_timesteps(self.config.num_inference_steps, device=self.device)
        return sched

    def _inpaint(
        self, images: np.ndarray, masks: np.ndarray, n_samples: int, generator: Any
    ) -> np.ndarray:
        import torch
        from diffusers.utils.torch_utils import randn_tensor

        g = torch_generator(generator)
        cfg = self.config
        b, s = images.shape[0], images.shape[-1]
        if self.model.training:
            self.model.eval()
        with torch.inference_mode():
            cond = self._condition(
                self.to_tensor(images)[:, None], self.to_tensor(masks)[:, None]
            ).repeat_interleave(n_samples, dim=0)
            sched = self.make_scheduler()
            unet = _unet_sample(self.model["unet"])
            shape = (b * n_samples, cfg.latent_channels, cfg.latent_size, cfg.latent_size)
            z = randn_tensor(shape, generator=g, device=cond.device) * sched.init_noise_sigma
            for t in sched.timesteps:
                inp = torch.cat([sched.scale_model_input(z, t), cond], dim=1)
                if self.backend == "torch":  # traced: bit-identical to eager, less Python
                    out = self.run_traced("unet", unet, inp, t)
                else:  # the exported UNet takes one float timestep per batch row
                    steps = t.float().reshape(1).expand(inp.shape[0])
                    out = self.run_exported("unet", lambda: self.model["unet"], inp, steps)
                z = sched.step(out, t, z, generator=g).prev_sample
            if self.backend == "torch":
                x = self.run_traced("decoder", _decoder(self.model["vae"]), z / self.scale)
            else:
                x = self.run_exported("decoder", lambda: _decoder(self.model["vae"]),
                                      z / self.scale)
            prob = signed_to_probability(x)
        return prob.reshape(b, n_samples, s, s).cpu().numpy().astype(np.float32)
