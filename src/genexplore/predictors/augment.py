"""Test-time augmentation: K = 8 predictions from a deterministic predictor.

A deterministic predictor (``lama``) returns the same map for every sample, so the
``samples`` uncertainty signal (:class:`genexplore.uncertainty.signals.SampleEntropy`) sees no
disagreement.  Test-time augmentation makes the disagreement: the observed map is
transformed by each of the 8 symmetries of the square (the dihedral group: 0-3 quarter
turns, each with and without a left-right flip; :func:`genexplore.predictors.data.dihedral`,
the same transforms the training data is augmented with), all 8 are predicted in **one**
batched call of the predictor's public :meth:`~genexplore.predictors.base.MapPredictor.predict_many`
(one forward pass of the network over a batch of 8), and each output is transformed back.
Where the network is sure, the 8 answers agree; where its guess depends on the orientation
of the context, they differ, and their mutual information is an epistemic signal.

Only square maps: a quarter turn of a non-square map changes its shape, and one batch needs
one shape.  Observed cells come back exact (every output restores them in its own frame
before it is turned back, and the transforms only permute cells).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from genexplore.core.config import check_int
from genexplore.core.errors import InputError
from genexplore.predictors.base import _as_cells
from genexplore.predictors.data import dihedral
from genexplore.world.grid import OccupancyGrid

#: The number of symmetries of the square.
N_TRANSFORMS = 8


def dihedral_inverse(arr: np.ndarray, k: int) -> np.ndarray:
    """The inverse of :func:`~genexplore.predictors.data.dihedral` ``k`` (on the last two axes).

    ``dihedral`` turns by ``k % 4`` quarter turns and then flips the columns if ``k >= 4``, so
    the inverse unflips first and then turns back.
    """
    out = arr[..., ::-1] if k >= 4 else arr
    return np.ascontiguousarray(np.rot90(out, -(k % 4), axes=(-2, -1)))


def _square_cells(observed: OccupancyGrid | np.ndarray) -> np.ndarray:
    cells = _as_cells(observed)
    if cells.shape[0] != cells.shape[1]:
        raise InputError(
            f"test-time augmentation needs a square map (its quarter turns must keep the shape), "
            f"got {cells.shape[0]}x{cells.shape[1]} cells"
        )
    return cells


def predict_augmented_many(
    predictor: Any,
    observed: list[OccupancyGrid | np.ndarray],
    *,
    n_transforms: int = N_TRANSFORMS,
    generator: Any = None,
) -> np.ndarray:
    """``float32 [B, n_transforms, H, W]``: each map's predictions under the first
    ``n_transforms`` symmetries (identity first), transformed back, from **one**
    ``predictor.predict_many`` call over all ``B * n_transforms`` transformed maps."""
    n = check_int("n_transforms", n_transforms, 1, N_TRANSFORMS)
    if len(observed) == 0:
        raise InputError("test-time augmentation needs at least one observed map")
    cells = [_square_cells(o) for o in observed]
    batch = [dihedral(c, k) for c in cells for k in range(n)]
    out = predictor.predict_many(batch, n_samples=1, generator=generator)[:, 0]
    h, w = cells[0].shape
    back = np.empty((len(cells), n, h, w), np.float32)
    for b in range(len(cells)):
        for k in range(n):
            back[b, k] = dihedral_inverse(out[b * n + k], k)
    return back


def predict_augmented(predictor: Any, observed: OccupancyGrid | np.ndarray, *,
                      n_transforms: int = N_TRANSFORMS, generator: Any = None) -> np.ndarray:
    """``float32 [n_transforms, H, W]``: :func:`predict_augmented_many` for one map."""
    return predict_augmented_many(predictor, [observed], n_transforms=n_transforms,
                                  generator=generator)[0]


class AugmentedPredictor:
    """A predictor whose ``n_samples`` samples are test-time augmentations of ``inner``.

    ``predict(observed, n_samples=k)`` returns the first ``k`` (1-8) dihedral predictions
    (``k = 8`` for the full group), so it drops in wherever a sampling predictor's K samples
    are expected; ``predict_many`` batches several maps into one call of the inner predictor.
    """

    stochastic = False

    def __init__(self, inner: Any) -> None:
        if not hasattr(inner, "predict_many"):
            raise InputError(f"AugmentedPredictor needs a map predictor, got {type(inner).__name__}")
        self.inner = inner
        self.name = f"{inner.name}+tta"
        self.config = inner.config

    @property
    def resolution(self) -> int:
        return self.inner.resolution

    def predict(self, observed: OccupancyGrid | np.ndarray, *, n_samples: int = N_TRANSFORMS,
                generator: Any = None) -> np.ndarray:
        return predict_augmented(self.inner, observed, n_transforms=n_samples, generator=generator)

    def predict_many(self, observed: list[OccupancyGrid | np.ndarray], *,
                     n_samples: int = N_TRANSFORMS, generator: Any = None) -> np.ndarray:
        return predict_augmented_many(self.inner, observed, n_transforms=n_samples,
                                      generator=generator)

    def __repr__(self) -> str:
        return f"AugmentedPredictor({self.inner!r})"
