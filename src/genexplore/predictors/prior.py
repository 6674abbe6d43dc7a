"""The prior predictor: no learning, every unknown cell predicted free.

Most of a town is open ground, so "unknown = free" is already right for most unknown cells
(``genexplore predictor evaluate`` reports how many).  It is the floor every learned family has
to beat, and the predictor of the paper's "observed-only" baseline: its occupied-cell IoU among
unknown cells is 0 by construction.

**The fast path.**  Through the base class a prediction is encoded to the model input (two
area-resize matrix products), "inpainted" with zeros and decoded back (bilinear or area
resampling, then the observed cells restored), which was 65 % of an environment step with this
predictor.  The result of that round trip is known in closed form: resampling an all-zero image
with non-negative weights gives +0.0 everywhere (clipping keeps it), and restoring the observed
cells then writes 1.0 on occupied and 0.0 on free cells.  So :meth:`PriorPredictor.predict_many`
returns ``float32(cells == occupied)`` for every sample directly, after the base class's own
validation (:meth:`MapPredictor._checked_cells`: same refusals, same messages, same size
limit).  A subclass that overrides ``_inpaint`` (a plug-in built on the prior) goes through the
base class as before, so its own inpainting is used.
:meth:`PriorPredictor._predict_many_resampled` keeps the encode / inpaint / decode
path reachable, only so a test can show the two give bit-identical arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from genexplore.predictors.base import MapPredictor
from genexplore.predictors.common import check_resolution  # noqa: F401  (importable here, as before)
from genexplore.world.grid import OCCUPIED, OccupancyGrid


@dataclass(frozen=True)
class PriorConfig:
    """``resolution``: encoding size in pixels; ``max_scale``: largest map side accepted, as a
    multiple of ``resolution`` (kept so the prior refuses the same maps the learned models do)."""

    resolution: int = 128
    max_scale: float = 2.0

    def __post_init__(self) -> None:
        check_resolution(self.resolution, self.max_scale)


class PriorPredictor(MapPredictor):
    """Unknown cells are free (probability 0); observed cells as observed (occupied 1, free 0)."""

    name = "prior"
    config_class = PriorConfig
    stochastic = False
    requires_checkpoint = False

    def _inpaint(
        self, images: np.ndarray, masks: np.ndarray, n_samples: int, generator: Any
    ) -> np.ndarray:
        b, s, _ = images.shape
        return np.zeros((b, n_samples, s, s), dtype=np.float32)

    def predict_many(
        self,
        observed: list[OccupancyGrid | np.ndarray],
        *,
        n_samples: int = 1,
        generator: Any = None,
    ) -> np.ndarray:
        """``float32 [B, n_samples, H, W]``: 1.0 on observed occupied cells, 0.0 elsewhere,
        without resampling (equal, bit for bit, to :meth:`_predict_many_resampled`)."""
        if type(self)._inpaint is not PriorPredictor._inpaint:
            # a subclass with an inpainting of its own (a plug-in built on the prior) gets it
            return self._predict_many_resampled(observed, n_samples=n_samples, generator=generator)
        cells = self._checked_cells(observed, n_samples, generator)
        out = np.empty((len(cells), int(n_samples), *cells[0].shape), dtype=np.float32)
        for i, c in enumerate(cells):
            out[i] = c == OCCUPIED  # broadcast over the samples; True -> 1.0, False -> +0.0
        return out

    def _predict_many_resampled(
        self,
        observed: list[OccupancyGrid | np.ndarray],
        *,
        n_samples: int = 1,
        generator: Any = None,
    ) -> np.ndarray:
        """The base class's encode / inpaint / decode path (for the bit-identity test only)."""
        return MapPredictor.predict_many(self, observed, n_samples=n_samples, generator=generator)
