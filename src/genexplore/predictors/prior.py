"""The prior predictor: no learning, every unknown cell predicted free.

Most of a town is open ground, so "unknown = free" is already right for most unknown cells
(design.md's probe: 61-84 % of the unknown cells).  It is the floor every learned family has
to beat, and the predictor of the paper's "observed-only" baseline: its occupied-cell IoU among
unknown cells is 0 by construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from genexplore.errors import InputError
from genexplore.predictors.base import MapPredictor


def check_resolution(resolution: int, max_scale: float) -> None:
    """Shared validation of the two fields every predictor config has."""
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)):
        raise InputError(f"resolution must be an integer number of pixels, got {resolution!r}")
    if not 8 <= int(resolution) <= 1024 or int(resolution) % 8:
        raise InputError(
            f"resolution must be a multiple of 8 in [8, 1024] pixels, got {resolution!r}"
        )
    if not (isinstance(max_scale, (int, float)) and 1.0 <= float(max_scale) <= 8.0):
        raise InputError(
            f"max_scale (largest map side / resolution) must be in [1, 8], got {max_scale!r}"
        )


@dataclass(frozen=True)
class PriorConfig:
    """``resolution``: encoding size in pixels; ``max_scale``: largest map side accepted, as a
    multiple of ``resolution`` (kept so the prior refuses the same maps the learned models do)."""

    resolution: int = 128
    max_scale: float = 2.0

    def __post_init__(self) -> None:
        check_resolution(self.resolution, self.max_scale)


class PriorPredictor(MapPredictor):
    """Unknown cells are free (probability 0); observed cells are restored by decoding."""

    name = "prior"
    config_class = PriorConfig
    stochastic = False
    requires_checkpoint = False

    def _inpaint(
        self, images: np.ndarray, masks: np.ndarray, n_samples: int, generator: Any
    ) -> np.ndarray:
        b, s, _ = images.shape
        return np.zeros((b, n_samples, s, s), dtype=np.float32)
