"""The prior predictor: no learning, every unknown cell predicted free.

Most of a town is open ground, so "unknown = free" is already right for most unknown cells
(``genexplore predictor evaluate`` reports how many).  It is the floor every learned family has
to beat, and the predictor of the paper's "observed-only" baseline: its occupied-cell IoU among
unknown cells is 0 by construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from genexplore.predictors.base import MapPredictor
from genexplore.predictors.common import check_resolution  # noqa: F401  (importable here, as before)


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
