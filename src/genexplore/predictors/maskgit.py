"""Masked iterative decoding over the ``lama`` network: coherent samples of the unseen map.

The shipped ``lama`` is deterministic: one prediction per map, which never draws a building of
which nothing was seen (its probability there is a low, smooth haze).  Sampling that haze cell
by cell gives speckle, not buildings, and feeding such cells back to ``lama`` does not help,
because it never saw scattered revealed cells in training.  This family follows MaskGIT
(Chang et al. 2022, "MaskGIT: Masked Generative Image Transformer"): the same network is
trained to inpaint an observation in which random *patches of the truth* have been revealed
as well, and sampling alternates predicting and revealing:

1. predict the occupancy probability ``p`` of every masked pixel (model resolution);
2. choose patches of still-masked pixels to reveal (``order``: ``random``, or ``confidence``:
   the most certain patches first, with Gumbel noise that falls over the rounds);
3. reveal them with values drawn from ``p`` by **one uniform number per patch** (a pixel is
   occupied where ``p > u``): each pixel is still Bernoulli(``p``) on its own, but the pixels of
   one patch are drawn together, so a patch turns into a blob where ``p`` is highest instead of
   speckle;
4. repeat with the revealed pixels as observations; the network completes a building around
   a revealed blob and clears the rest, since it was trained on truth patches revealed so.

The patch side falls over the rounds (``patch_px``, coarse to fine), and the share of the
initially masked pixels left masked after round ``r`` of ``R`` follows MaskGIT's cosine
schedule ``cos(pi / 2 * (r + 1) / (R + 1))``.  A sample is the revealed pixels (0 or 1) and
the final prediction's probability on the pixels still masked.  The ``K = n_samples`` chains of
every map run as one batch of ``B * K``, after one first prediction per map (the same for
all its chains): ``1 + K * len(patch_px)`` network evaluations per map.

Training (:meth:`MaskedDecodingPredictor.training_loss`): with probability ``reveal_prob`` a
training sample gets a share ``U(0, reveal_max)`` of its masked patches (side drawn from
``train_patch_px``, grid offset random) revealed from the truth (occupied where the
area-averaged truth is above 0.5); the revealed pixels then count as known (weight
``known_weight``) and the loss is ``lama``'s (BCE + Sobel-gradient) on the rest.  Training
starts from the shipped ``lama`` weights (:attr:`init_from_families`): the architecture is the
same, only the inputs differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from genexplore.core.config import check_choice, check_int, check_range
from genexplore.core.errors import InputError
from genexplore.predictors.lama import LamaConfig, LamaPredictor
from genexplore.predictors.torch_base import torch_generator

ORDERS = ("random", "confidence")


def _check_patches(name: str, value: Any, resolution: int, *, allow_empty: bool) -> tuple[int, ...]:
    if isinstance(value, list):
        value = tuple(value)
    if not isinstance(value, tuple) or (not value and not allow_empty):
        raise InputError(f"{name} must be a {'' if allow_empty else 'non-empty '}list of patch "
                         f"sides in pixels, got {value!r}")
    if len(value) > 64:
        raise InputError(f"{name} has {len(value)} entries; at most 64")
    for side in value:
        check_int(f"{name} entry", side, 1, resolution)
    return tuple(int(v) for v in value)


@dataclass(frozen=True)
class MaskedDecodingConfig(LamaConfig):
    """``lama``'s network and loss (:class:`~genexplore.predictors.lama.LamaConfig`) plus:

    ``patch_px``: the patch side (model pixels) revealed in each sampling round, coarse to fine;
    its length is the number of reveal rounds (one more network evaluation gives the final
    probabilities); ``order``: which masked patches are revealed first (``random`` or
    ``confidence``); ``confidence_noise``: the Gumbel noise scale of ``confidence`` in the first
    round (it falls linearly to 0 over the rounds);
    ``reveal_prob``: share of training samples with truth patches revealed; ``reveal_max``:
    largest share of a sample's masked patches revealed; ``train_patch_px``: patch sides drawn
    from (uniformly) for a training sample.
    """

    patch_px: tuple[int, ...] = (16, 8, 4)
    order: str = "random"
    confidence_noise: float = 1.0
    reveal_prob: float = 0.85
    reveal_max: float = 0.9
    train_patch_px: tuple[int, ...] = (4, 8, 16)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "patch_px", _check_patches(
            "patch_px", self.patch_px, self.resolution, allow_empty=True))
        object.__setattr__(self, "train_patch_px", _check_patches(
            "train_patch_px", self.train_patch_px, self.resolution, allow_empty=False))
        check_choice("order", self.order, ORDERS)
        check_range("confidence_noise", self.confidence_noise, 0.0, 100.0)
        check_range("reveal_prob", self.reveal_prob, 0.0, 1.0)
        check_range("reveal_max", self.reveal_max, 0.0, 1.0)


def masked_share_after(round_index: int, n_rounds: int) -> float:
    """Share of the initially masked pixels still masked after reveal round ``round_index``
    (0-based) of ``n_rounds``: MaskGIT's cosine schedule, 1 before the first round."""
    return math.cos(math.pi / 2.0 * (round_index + 1) / (n_rounds + 1))


def patch_ids(size: int, side: int, offset_y: int = 0, offset_x: int = 0):
    """``int64 [size, size]`` index of the ``side`` x ``side`` patch each pixel is in (the grid
    shifted by the offsets), and the number of patches."""
    import torch

    n = (size + side - 1) // side + 1
    rows = (torch.arange(size) + offset_y) // side
    cols = (torch.arange(size) + offset_x) // side
    return rows[:, None] * n + cols[None, :], n * n


def reveal_truth_patches(image, mask, target, generator, *, reveal_prob: float,
                         reveal_max: float, patch_sides: tuple[int, ...]):
    """The training inputs with random patches of the truth revealed (module docstring).

    ``image``, ``mask``, ``target``: ``[B, 1, S, S]``; returns ``(image, mask)`` new tensors in
    which revealed pixels hold the truth (``image`` 0 occupied / 1 free) and ``mask`` 0."""
    import torch

    b, _, s, _ = mask.shape
    dev = mask.device
    apply = torch.rand(b, generator=generator, device=dev) < reveal_prob
    share = torch.rand(b, generator=generator, device=dev) * reveal_max
    which = torch.randint(len(patch_sides), (b,), generator=generator, device=dev)
    reveal = torch.zeros_like(mask, dtype=torch.bool)
    for k, side in enumerate(patch_sides):
        offset = torch.randint(side, (2,), generator=generator, device=dev)
        ids, n_patches = patch_ids(s, side, int(offset[0]), int(offset[1]))
        chosen = torch.rand(b, n_patches, generator=generator, device=dev) < share[:, None]
        picked = chosen[:, ids.to(dev).reshape(-1)].reshape(b, 1, s, s)
        reveal |= picked & (which == k)[:, None, None, None]
    reveal &= (mask > 0.5) & apply[:, None, None, None]
    truth_image = 1.0 - (target > 0.5).to(image.dtype)
    return torch.where(reveal, truth_image, image), torch.where(reveal, torch.zeros_like(mask), mask)


class MaskedDecodingPredictor(LamaPredictor):
    """Samples by masked iterative decoding with the ``lama`` network (module docstring)."""

    name = "maskgit"
    config_class = MaskedDecodingConfig
    stochastic = True
    #: Checkpoints of these families may start a training run: the network is ``lama``'s.
    init_from_families: ClassVar[tuple[str, ...]] = ("lama",)

    def training_loss(self, batch: dict[str, Any], generator: Any = None):
        cfg = self.config
        if cfg.reveal_prob > 0 and cfg.reveal_max > 0:
            image, mask = reveal_truth_patches(
                batch["image"], batch["mask"], batch["target"], generator,
                reveal_prob=cfg.reveal_prob, reveal_max=cfg.reveal_max,
                patch_sides=cfg.train_patch_px)
            batch = {**batch, "image": image, "mask": mask}
        return super().training_loss(batch, generator)

    def _probabilities(self, image, mask):
        import torch

        logits = self.run_traced("network", self.model, image, mask).float()
        temperature = self.config.temperature
        if temperature != 1.0:
            logits = logits / temperature
        return torch.sigmoid(logits)

    def _inpaint(
        self, images: np.ndarray, masks: np.ndarray, n_samples: int, generator: Any
    ) -> np.ndarray:
        import torch

        cfg = self.config
        gen = torch_generator(generator, self.device)
        b, s = images.shape[0], images.shape[-1]
        k = int(n_samples)
        image = self.to_tensor(images)[:, None]
        mask = self.to_tensor(masks)[:, None]
        if self.model.training:
            self.model.eval()
        n_rounds = len(cfg.patch_px)
        with torch.inference_mode():
            # the first prediction is the same for the K chains of a map: computed once
            prob = self._probabilities(image, mask).repeat_interleave(k, dim=0)
            image = image.repeat_interleave(k, dim=0)  # [B*K, 1, S, S]
            mask = mask.repeat_interleave(k, dim=0)
            masked0 = (mask > 0.5).flatten(1).sum(1).float()  # [B*K]
            for r, side in enumerate(cfg.patch_px):
                if r:
                    prob = self._probabilities(image, mask)
                image, mask = self._reveal_round(image, mask, prob, masked0, r, n_rounds, side, gen)
            if n_rounds:
                prob = self._probabilities(image, mask)
            out = torch.where(mask > 0.5, prob, 1.0 - image)
        return out[:, 0].reshape(b, k, s, s).float().cpu().numpy()

    def _reveal_round(self, image, mask, prob, masked0, r, n_rounds, side, gen):
        """Reveal round ``r``: patches of side ``side`` chosen and drawn (module docstring)."""
        import torch

        cfg = self.config
        n, _, s, _ = mask.shape
        dev = mask.device
        offset = torch.randint(side, (2,), generator=gen, device=dev)
        ids, n_patches = patch_ids(s, side, int(offset[0]), int(offset[1]))
        flat_ids = ids.to(dev).reshape(-1)
        masked = (mask > 0.5).reshape(n, -1).float()
        per_patch = torch.zeros(n, n_patches, device=dev).index_add_(1, flat_ids, masked)
        candidate = per_patch > 0
        # how many masked pixels should remain after this round
        goal = masked0 * masked_share_after(r, n_rounds)
        to_reveal = (masked.sum(1) - goal).clamp_min(0.0)
        if cfg.order == "confidence":
            certain = (2.0 * prob - 1.0).abs().reshape(n, -1) * masked
            score = torch.zeros(n, n_patches, device=dev).index_add_(1, flat_ids, certain)
            score = score / per_patch.clamp_min(1.0)
            scale = cfg.confidence_noise * (1.0 - r / max(n_rounds, 1))
            if scale > 0:
                u = torch.rand(n, n_patches, generator=gen, device=dev).clamp(1e-9, 1 - 1e-9)
                score = score + scale * -torch.log(-torch.log(u))
        else:
            score = torch.rand(n, n_patches, generator=gen, device=dev)
        score = torch.where(candidate, score, torch.full_like(score, -math.inf))
        order = torch.argsort(score, dim=1, descending=True)
        counts = torch.gather(per_patch, 1, order)
        before = counts.cumsum(1) - counts  # masked pixels revealed before each patch in order
        take_sorted = (before < to_reveal[:, None]) & (counts > 0)
        take = torch.zeros_like(take_sorted).scatter_(1, order, take_sorted)
        reveal = take[:, flat_ids].reshape(n, 1, s, s) & (mask > 0.5)
        u = torch.rand(n, n_patches, generator=gen, device=dev)[:, flat_ids].reshape(n, 1, s, s)
        occupied = (prob > u).to(image.dtype)
        image = torch.where(reveal, 1.0 - occupied, image)
        mask = torch.where(reveal, torch.zeros_like(mask), mask)
        return image, mask
