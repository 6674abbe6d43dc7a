"""A LaMa-style feed-forward inpainting network with fast Fourier convolutions.

Architecture (after Suvorov et al. 2021, "Resolution-robust Large Mask Inpainting with
Fourier Convolutions", adapted to one-channel occupancy maps and sized for a 2-core CPU):

* input: 2 channels, the encoded map ``2 * image - 1`` (occupied -1, unknown 0, free +1) and
  the mask (1 = unknown), at ``resolution`` x ``resolution``;
* a 7x7 stem, ``n_downsample`` stride-2 3x3 convolutions (channels double each time);
* ``n_blocks`` residual **FFC blocks** at the bottleneck: each FFC splits its channels into a
  local part (3x3 convolutions) and a global part (a *spectral transform*: 1x1 conv, then a
  Fourier unit that applies a 1x1 convolution to the real and imaginary parts of
  ``torch.fft.rfft2`` of the features and transforms back with ``irfft2``), with the four
  cross paths local->local, local->global, global->local (3x3 convs) and global->global
  (spectral).  The Fourier unit gives every layer an image-wide receptive field, which is what
  lets the net continue a street or a row of buildings across a large unknown region;
* ``n_downsample`` transposed convolutions back to full resolution and a 7x7 head that also
  sees the input (so thin observed walls reach the output directly); output: occupancy logits.

The default size (16 base channels, 3 downsamplings to a 16 x 16 x 128 bottleneck, 4 FFC
blocks, about 0.9 M parameters) is what trains to useful quality in tens of minutes on a
shared 2-core CPU; Big-LaMa is ~50 M parameters at 256 x 256.

Normalisation is GroupNorm (BatchNorm at batch 8 made the validation loss noisy); the FFT
always runs in float32 (``torch.fft`` has no bfloat16 kernels), the rest may run under bf16
autocast (``LamaConfig.inference_dtype``, and the trainer's ``bf16`` option).

Loss (:meth:`LamaPredictor.training_loss`), on the occupancy probability target
``batch["target"]`` (the area-averaged truth at model resolution):

* **BCE** (binary cross-entropy with logits; optionally focal with ``focal_gamma > 0``) per
  pixel, weighted 1 on unknown pixels (``mask == 1``) and ``known_weight`` on known ones,
  normalised by the total weight;
* plus ``gradient_weight`` x a **multi-scale Sobel-gradient loss**: the L1 distance between
  the Sobel gradients (x and y) of the predicted and the true occupancy probability at scales
  1, 1/2 and 1/4 (average pooling), weighted like the BCE.  It is an edge/structure loss that
  plays the role LaMa's high-receptive-field perceptual loss plays (rewarding sharp, correctly
  placed walls over blurry blobs); it is *not* a perceptual loss, since no pretrained feature
  network is available offline here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from genexplore.core.config import check_choice, check_int, check_positive, check_range
from genexplore.core.errors import InputError
from genexplore.predictors.backends import BACKENDS
from genexplore.predictors.common import check_resolution
from genexplore.predictors.torch_base import TorchPredictor


@dataclass(frozen=True)
class LamaConfig:
    """Size of the network and weights of its loss.

    ``resolution``: square model input in pixels (a multiple of ``2 ** n_downsample``);
    ``max_scale``: largest accepted map side as a multiple of ``resolution``;
    ``base_channels``: channels after the stem (doubled by each downsampling);
    ``n_downsample``: stride-2 stages; ``n_blocks``: residual FFC blocks at the bottleneck;
    ``ratio_global``: fraction of bottleneck channels in the global (spectral) branch;
    ``known_weight``: BCE weight of known pixels relative to unknown ones;
    ``gradient_weight``: weight of the multi-scale Sobel-gradient loss;
    ``focal_gamma``: focal-loss exponent (0 = plain BCE);
    ``inference_dtype``: ``"float32"`` or ``"bfloat16"`` (autocast) for :meth:`predict`;
    ``temperature``: prediction logits are divided by it before the sigmoid (temperature
    scaling, fitted on held-out snapshots by :mod:`genexplore.predictors.calibration`; 1.0 =
    the raw network; training never uses it).
    """

    resolution: int = 128
    max_scale: float = 2.0
    base_channels: int = 16
    n_downsample: int = 3
    n_blocks: int = 4
    ratio_global: float = 0.75
    known_weight: float = 0.1
    gradient_weight: float = 1.0
    focal_gamma: float = 0.0
    inference_dtype: str = "float32"
    temperature: float = 1.0

    def __post_init__(self) -> None:
        check_resolution(self.resolution, self.max_scale)
        check_int("base_channels", self.base_channels, 1, 1024)
        check_int("n_downsample", self.n_downsample, 1, 4)
        check_int("n_blocks", self.n_blocks, 1, 64)
        if self.resolution % (2 ** self.n_downsample):
            raise InputError(
                f"resolution {self.resolution} must be divisible by 2 ** n_downsample "
                f"= {2 ** self.n_downsample}"
            )
        check_range("ratio_global", self.ratio_global, 0.0, 1.0)
        bottleneck = self.base_channels * 2 ** self.n_downsample
        n_global = int(round(bottleneck * self.ratio_global))
        if not 0 < n_global < bottleneck or n_global % 2:
            raise InputError(
                f"ratio_global {self.ratio_global} gives {n_global} of {bottleneck} bottleneck "
                "channels to the global branch; it needs an even number of global channels "
                "and at least one local channel"
            )
        check_positive("known_weight", self.known_weight, allow_zero=True)
        check_positive("gradient_weight", self.gradient_weight, allow_zero=True)
        check_positive("focal_gamma", self.focal_gamma, allow_zero=True)
        check_range("temperature", self.temperature, 0.01, 100.0)
        check_choice("inference_dtype", self.inference_dtype, ("float32", "bfloat16"))


def _groups(channels: int) -> int:
    """GroupNorm groups: 8 when they divide the channels, else the largest divisor <= 8."""
    for g in (8, 4, 2, 1):
        if channels % g == 0:
            return g
    return 1  # pragma: no cover


def build_network(config: LamaConfig):
    """The ``torch.nn.Module`` for ``config`` (classes defined here to keep torch lazy)."""
    import torch
    from torch import nn

    def norm(ch: int) -> nn.Module:
        return nn.GroupNorm(_groups(ch), ch)

    class FourierUnit(nn.Module):
        """1x1 convolution in the frequency domain (real and imaginary parts as channels)."""

        def __init__(self, channels: int) -> None:
            super().__init__()
            self.conv = nn.Conv2d(2 * channels, 2 * channels, 1, bias=False)
            self.norm = norm(2 * channels)
            self.act = nn.ReLU(inplace=True)

        def forward(self, x):
            b, c, h, w = x.shape
            with torch.autocast(device_type=x.device.type, enabled=False):
                f = torch.fft.rfft2(x.float(), norm="ortho")  # [b, c, h, w//2+1] complex
                f = torch.cat([f.real, f.imag], dim=1)
                f = self.act(self.norm(self.conv(f)))
                real, imag = f.chunk(2, dim=1)
                out = torch.fft.irfft2(torch.complex(real, imag), s=(h, w), norm="ortho")
            return out.to(x.dtype)

    class SpectralTransform(nn.Module):
        """LaMa's global branch: reduce, Fourier unit (with a residual), expand."""

        def __init__(self, c_in: int, c_out: int) -> None:
            super().__init__()
            mid = c_out // 2
            self.reduce = nn.Sequential(nn.Conv2d(c_in, mid, 1, bias=False), norm(mid),
                                        nn.ReLU(inplace=True))
            self.fu = FourierUnit(mid)
            self.expand = nn.Conv2d(mid, c_out, 1, bias=False)

        def forward(self, x):
            x = self.reduce(x)
            return self.expand(x + self.fu(x))

    class FFC(nn.Module):
        """Fast Fourier convolution: local and global branches with four cross paths."""

        def __init__(self, c_local: int, c_global: int) -> None:
            super().__init__()

            def conv3(a: int, b: int) -> nn.Module:
                return nn.Conv2d(a, b, 3, padding=1, padding_mode="reflect", bias=False)

            self.l2l = conv3(c_local, c_local)
            self.l2g = conv3(c_local, c_global)
            self.g2l = conv3(c_global, c_local)
            self.g2g = SpectralTransform(c_global, c_global)
            self.norm_l = norm(c_local)
            self.norm_g = norm(c_global)
            self.act = nn.ReLU(inplace=True)

        def forward(self, xl, xg):
            yl = self.act(self.norm_l(self.l2l(xl) + self.g2l(xg)))
            yg = self.act(self.norm_g(self.l2g(xl) + self.g2g(xg)))
            return yl, yg

    class FFCResBlock(nn.Module):
        def __init__(self, c_local: int, c_global: int) -> None:
            super().__init__()
            self.ffc1 = FFC(c_local, c_global)
            self.ffc2 = FFC(c_local, c_global)

        def forward(self, xl, xg):
            yl, yg = self.ffc2(*self.ffc1(xl, xg))
            return xl + yl, xg + yg

    class LamaNet(nn.Module):
        def __init__(self, cfg: LamaConfig) -> None:
            super().__init__()
            c = cfg.base_channels
            self.stem = nn.Sequential(
                nn.Conv2d(2, c, 7, padding=3, padding_mode="reflect", bias=False), norm(c),
                nn.ReLU(inplace=True),
            )
            down = []
            for i in range(cfg.n_downsample):
                a, b = c * 2**i, c * 2 ** (i + 1)
                down += [nn.Conv2d(a, b, 3, stride=2, padding=1, bias=False), norm(b),
                         nn.ReLU(inplace=True)]
            self.down = nn.Sequential(*down)
            bottleneck = c * 2 ** cfg.n_downsample
            self.n_global = int(round(bottleneck * cfg.ratio_global))
            self.n_local = bottleneck - self.n_global
            self.blocks = nn.ModuleList(
                FFCResBlock(self.n_local, self.n_global) for _ in range(cfg.n_blocks)
            )
            up = []
            for i in reversed(range(cfg.n_downsample)):
                a, b = c * 2 ** (i + 1), c * 2**i
                up += [nn.ConvTranspose2d(a, b, 3, stride=2, padding=1, output_padding=1,
                                          bias=False), norm(b), nn.ReLU(inplace=True)]
            self.up = nn.Sequential(*up)
            self.head = nn.Conv2d(c + 2, 1, 7, padding=3, padding_mode="reflect")

        def forward(self, image, mask):
            """``image``, ``mask``: ``[B, 1, S, S]``; returns occupancy logits ``[B, 1, S, S]``."""
            x = torch.cat([2.0 * image - 1.0, mask], dim=1)
            h = self.down(self.stem(x))
            xl, xg = h[:, : self.n_local], h[:, self.n_local:]
            for block in self.blocks:
                xl, xg = block(xl, xg)
            h = self.up(torch.cat([xl, xg], dim=1))
            return self.head(torch.cat([h, x.to(h.dtype)], dim=1))

    return LamaNet(config)


def shift_sum_head(conv):
    """The network's last convolution (``k x k``, one output channel, reflect padding)
    computed as a ``1 x 1`` convolution to ``k * k`` channels followed by a sum of the
    ``k * k`` shifted channel planes.

    The same arithmetic in another order (so equal up to float rounding, about 1e-6 in
    probability): the direct form is a matrix-vector product over an im2col buffer of
    ``k * k * channels`` rows at full resolution, which the CPU convolution kernels run
    several times slower than the ``1 x 1`` form's matrix-matrix product.  The exported
    backends (:mod:`genexplore.predictors.backends`) run the network with this head.
    """
    import torch
    import torch.nn.functional as F
    from torch import nn

    class ShiftSumConv(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            k = conv.kernel_size[0]
            self.k, self.pad = k, conv.padding[0]
            w = conv.weight.detach()[0]  # [c, k, k]
            self.register_buffer("weight", w.permute(1, 2, 0).reshape(k * k, -1, 1, 1).clone())
            bias = conv.bias.detach() if conv.bias is not None else torch.zeros(1)
            self.register_buffer("bias", bias.reshape(1, 1, 1, 1).clone())

        def extra_repr(self) -> str:
            return f"kernel={self.k}, padding={self.pad} (reflect)"

        def forward(self, x):
            h, w, k, p = x.shape[-2], x.shape[-1], self.k, self.pad
            y = F.conv2d(F.pad(x, (p, p, p, p), mode="reflect"), self.weight)
            out = self.bias + y[:, 0:1, 0:h, 0:w]
            for i in range(k):
                for j in range(k):
                    if i or j:
                        out = out + y[:, i * k + j: i * k + j + 1, i: i + h, j: j + w]
            return out

    if conv.out_channels != 1 or conv.padding_mode != "reflect" or conv.groups != 1:
        raise InputError("shift_sum_head needs a one-output, reflect-padded, ungrouped conv")
    return ShiftSumConv()


def inference_network(model):
    """A copy of ``model`` (a :func:`build_network` module) with the head of
    :func:`shift_sum_head`, for inference only (the copy shares no tensors with ``model``)."""
    import copy

    fast = copy.deepcopy(model).eval()
    fast.head = shift_sum_head(model.head)
    return fast


def sobel_gradient_loss(prob, target, weight, scales: tuple[int, ...] = (1, 2, 4)):
    """Multi-scale Sobel-gradient L1 between ``prob`` and ``target`` (all ``[B, 1, S, S]``).

    At each scale both maps (and the pixel ``weight``) are average-pooled, their x and y Sobel
    gradients are compared with L1, and the weighted means are averaged over the scales.
    """
    import torch
    import torch.nn.functional as F

    kx = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]],
                      dtype=prob.dtype, device=prob.device) / 8.0
    kernel = torch.stack([kx, kx.T])[:, None]  # [2, 1, 3, 3]
    total = prob.new_zeros(())
    for s in scales:
        p, t, w = (F.avg_pool2d(v, s) if s > 1 else v for v in (prob, target, weight))
        diff = (F.conv2d(p, kernel, padding=1) - F.conv2d(t, kernel, padding=1)).abs()
        total = total + (diff * w).sum() / (2.0 * w.sum()).clamp_min(1e-8)
    return total / len(scales)


class LamaPredictor(TorchPredictor):
    """Deterministic LaMa-style inpainting: every sample of one map is the same prediction."""

    name = "lama"
    backends = BACKENDS
    config_class = LamaConfig
    stochastic = False
    requires_checkpoint = True

    def build_model(self):
        return build_network(self.config)

    def forward_logits(self, image, mask):
        """Occupancy logits ``[B, 1, S, S]`` (float32) from ``image``/``mask`` ``[B, 1, S, S]``."""
        return self.model(image, mask).float()

    def training_loss(self, batch: dict[str, Any], generator: Any = None):
        """BCE (+focal) on unknown pixels (known ones weighted ``known_weight``) plus the
        multi-scale Sobel-gradient loss; returns ``(loss, {"bce": .., "gradient": ..})``."""
        import torch
        import torch.nn.functional as F

        cfg = self.config
        image, mask, target = batch["image"], batch["mask"], batch["target"]
        logits = self.forward_logits(image, mask)
        weight = mask + cfg.known_weight * (1.0 - mask)
        bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
        prob = torch.sigmoid(logits)
        if cfg.focal_gamma > 0:
            p_true = prob * target + (1.0 - prob) * (1.0 - target)
            bce = bce * (1.0 - p_true).pow(cfg.focal_gamma)
        bce_loss = (bce * weight).sum() / weight.sum().clamp_min(1e-8)
        loss = bce_loss
        logs = {"bce": float(bce_loss.detach())}
        if cfg.gradient_weight > 0:
            grad_loss = sobel_gradient_loss(prob, target, weight)
            loss = loss + cfg.gradient_weight * grad_loss
            logs["gradient"] = float(grad_loss.detach())
        return loss, logs

    def _inpaint(
        self, images: np.ndarray, masks: np.ndarray, n_samples: int, generator: Any
    ) -> np.ndarray:
        import torch

        image = self.to_tensor(images)[:, None]
        mask = self.to_tensor(masks)[:, None]
        if self.model.training:  # eval() walks every submodule: a cost on each mission step
            self.model.eval()
        bf16 = self.config.inference_dtype == "bfloat16" and self.backend == "torch"
        with torch.inference_mode(), torch.autocast(
            device_type=image.device.type, dtype=torch.bfloat16, enabled=bf16
        ):
            if self.backend == "torch" and not bf16:
                logits = self.run_traced("network", self.model, image, mask).float()
            elif self.backend == "torch":  # autocast: eager (a trace would fix its casts)
                logits = self.forward_logits(image, mask)
            else:  # the exported graph (float32; inference_dtype applies to torch only)
                logits = self.run_exported(
                    "network", lambda: inference_network(self.model), image, mask)
            temperature = getattr(self.config, "temperature", 1.0)  # subclasses' configs
            if temperature != 1.0:
                logits = logits / temperature
            prob = torch.sigmoid(logits)[:, 0]
        out = prob.float().cpu().numpy()
        return np.repeat(out[:, None], n_samples, axis=1)
