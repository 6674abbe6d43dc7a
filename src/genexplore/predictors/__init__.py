"""Map predictors: inpaint the unknown cells of a partial occupancy map.

Every family implements :class:`~genexplore.predictors.base.MapPredictor`; pick one by name::

    from genexplore.predictors import load_predictor
    predictor = load_predictor("default")          # the shipped default checkpoint
    probs = predictor.predict(observed, n_samples=4, generator=rng)   # float32 [4, H, W]

Names: ``prior`` (no learning), ``lama``, ``repaint``, ``ldm``, ``sd``; ``default`` is an
alias for the shipped checkpoint with the best quality for its speed.  Torch and diffusers
are imported only when a learned predictor is built.

Plug-in families (an installed package's ``genexplore.predictors`` entry point, or
:func:`register_predictor`, which refuses a taken name unless ``replace=True``) can check
themselves with :func:`check_predictor`.  The names live in :data:`PREDICTORS`, a
:class:`~genexplore.core.registry.Registry` like those of the rewards and the signals.
"""

from genexplore.predictors.checker import PredictorCheckError, check_predictor
from genexplore.predictors.registry import (
    DEFAULT_PREDICTOR,
    PREDICTORS,
    available_predictors,
    load_predictor,
    make_predictor,
    register_predictor,
    shipped_checkpoint,
)

__all__ = [
    "DEFAULT_PREDICTOR",
    "PREDICTORS",
    "PredictorCheckError",
    "check_predictor",
    "available_predictors",
    "load_predictor",
    "make_predictor",
    "register_predictor",
    "shipped_checkpoint",
]
