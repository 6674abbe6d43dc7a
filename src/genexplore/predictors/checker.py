"""A conformance check for predictor families, for plug-in authors (like Gymnasium's
``check_env``)::

    from genexplore.predictors import check_predictor
    check_predictor(MyPredictor(MyConfig(resolution=32)))     # or check_predictor("mine", resolution=32)

It builds a tiny observed map and checks what the rest of genexplore relies on: that
:meth:`~genexplore.predictors.base.MapPredictor.predict` returns ``float32 [n_samples, H, W]``
probabilities in ``[0, 1]`` with every observed cell restored exactly, leaves its input alone,
accepts every documented kind of generator, is a pure function of the generator (same seed,
same maps), gives ``n_samples`` maps (all equal unless the family is ``stochastic``), agrees
with :meth:`predict_many` (given a list of maps or one ``uint8 [B, H, W]`` array), refuses maps
larger than the model handles, and that ``save_pretrained`` / ``MapPredictor.from_pretrained``
give back an equal config and the same predictions.  A failure raises
:class:`PredictorCheckError` (an ``AssertionError``) saying which rule broke; doubts that are
not errors (a ``stochastic`` family whose samples never differ, within one call or between two
seeds: a model that is merely untrained can do that) are :class:`PredictorCheckWarning`
warnings, which a test suite can turn into errors for its own families.
"""

from __future__ import annotations

import dataclasses
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN


class PredictorCheckError(AssertionError):
    """A predictor broke a rule of the :class:`~genexplore.predictors.base.MapPredictor`
    interface (the message names the rule)."""


class PredictorCheckWarning(UserWarning):
    """A doubt about a predictor that is not a broken rule (the message says which)."""


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise PredictorCheckError(message)


def tiny_observed_map(shape: tuple[int, int], seed: int = 0) -> np.ndarray:
    """A partial map: free ground with buildings, a known disc and a known corridor, the rest
    unknown (``uint8`` cell states)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    truth = np.full(shape, FREE, np.uint8)
    for _ in range(4):
        bh, bw = int(rng.integers(2, max(3, h // 3))), int(rng.integers(2, max(3, w // 3)))
        r, c = int(rng.integers(0, max(1, h - bh))), int(rng.integers(0, max(1, w - bw)))
        truth[r: r + bh, c: c + bw] = OCCUPIED
    rr, cc = np.mgrid[:h, :w]
    known = (rr - h / 3) ** 2 + (cc - w / 3) ** 2 <= (min(h, w) / 3) ** 2
    known[h // 2: h // 2 + 2, :] = True
    return np.where(known, truth, UNKNOWN).astype(np.uint8)


def check_predictor(
    predictor_or_name: Any,
    *,
    shape: tuple[int, int] | None = None,
    n_samples: int = 2,
    seed: int = 0,
    round_trip: bool = True,
    **config: Any,
):
    """Check that a predictor (an instance, or a registered name built with ``config``'s
    fields) follows the :class:`~genexplore.predictors.base.MapPredictor` interface.

    ``shape``: the observed map's shape (default: a non-square map a little smaller than the
    model input); ``n_samples``: samples per call; ``round_trip``: also save and reload it
    (through the registry, so the family must be registered under its ``name``, and that name
    must not belong to another class).  Returns the
    predictor checked; raises :class:`PredictorCheckError` on the first broken rule.
    """
    from genexplore.predictors.base import MapPredictor
    from genexplore.predictors.registry import make_predictor

    if isinstance(predictor_or_name, str):
        predictor = make_predictor(predictor_or_name, **config)
    else:
        _require(not config, "pass config fields only with a predictor name")
        predictor = predictor_or_name
    cls = type(predictor)
    where = f"{cls.__name__} ({getattr(predictor, 'name', '?')!r})"

    # -- the class --------------------------------------------------------------------------
    _require(isinstance(predictor, MapPredictor), f"{where} is not a MapPredictor")
    _require(isinstance(cls.name, str) and bool(cls.name), f"{where}: set the class attribute "
             "'name' to the family's registry name")
    _require(dataclasses.is_dataclass(cls.config_class)
             and cls.config_class.__dataclass_params__.frozen,
             f"{where}: config_class must be a frozen dataclass")
    _require(isinstance(predictor.config, cls.config_class),
             f"{where}: config is not a {cls.config_class.__name__}")
    for field in ("resolution", "max_scale"):
        _require(hasattr(predictor.config, field), f"{where}: its config has no {field!r}")
    res = predictor.resolution
    _require(isinstance(res, int) and res >= 8, f"{where}: resolution must be an int >= 8")
    limit = int(predictor.config.max_scale * res)

    # -- one prediction ---------------------------------------------------------------------
    if shape is None:
        shape = (max(8, min(limit, res) - 3), max(8, min(limit, res) - 7))
    obs = tiny_observed_map(shape, seed)
    frozen_obs = obs.copy()
    out = predictor.predict(obs, n_samples=n_samples, generator=np.random.default_rng(seed))
    _require(np.array_equal(obs, frozen_obs), f"{where}: predict() changed its input map")
    _require(isinstance(out, np.ndarray), f"{where}: predict() must return a numpy array")
    _require(out.shape == (n_samples, *shape),
             f"{where}: predict() returned shape {out.shape}, expected {(n_samples, *shape)}")
    _require(out.dtype == np.float32, f"{where}: predict() returned {out.dtype}, expected float32")
    _require(bool(np.isfinite(out).all()), f"{where}: predict() returned non-finite values")
    _require(bool(((out >= 0) & (out <= 1)).all()),
             f"{where}: predict() returned probabilities outside [0, 1]")
    _require(bool((out[:, obs == OCCUPIED] == 1.0).all() and (out[:, obs == FREE] == 0.0).all()),
             f"{where}: observed cells are not restored exactly (occupied 1.0, free 0.0)")

    # -- generators and determinism ---------------------------------------------------------
    again = predictor.predict(obs, n_samples=n_samples, generator=np.random.default_rng(seed))
    _require(np.array_equal(out, again),
             f"{where}: two calls with equal numpy generators gave different maps; draw all "
             "randomness from the generator argument")
    by_int = predictor.predict(obs, n_samples=n_samples, generator=seed)
    _require(np.array_equal(by_int, predictor.predict(obs, n_samples=n_samples, generator=seed)),
             f"{where}: two calls with the same int seed gave different maps")
    torch_gen = _torch_generator(seed)
    for generator in [None] + ([torch_gen] if torch_gen is not False else []):
        got = predictor.predict(obs, n_samples=1, generator=generator)
        _require(got.shape == (1, *shape), f"{where}: predict(generator={generator!r}) "
                 f"returned shape {got.shape}")
    unknown = obs == UNKNOWN
    if cls.stochastic:
        if n_samples > 1 and all(np.array_equal(out[0][unknown], o[unknown]) for o in out[1:]):
            warnings.warn(f"{where} is marked stochastic but its {n_samples} samples are "
                          "identical", PredictorCheckWarning, stacklevel=2)
        reseeded = predictor.predict(obs, n_samples=n_samples,
                                     generator=np.random.default_rng(seed + 1))
        if np.array_equal(out[:, unknown], reseeded[:, unknown]):
            warnings.warn(f"{where} is marked stochastic but two different seeds gave the same "
                          "maps; draw the samples from the generator argument",
                          PredictorCheckWarning, stacklevel=2)
    else:
        _require(all(np.array_equal(out[0], o) for o in out[1:]),
                 f"{where} is not marked stochastic but its {n_samples} samples differ; set "
                 "the class attribute stochastic = True, or give equal samples")
    one = predictor.predict(obs, n_samples=1, generator=np.random.default_rng(seed))
    _require(one.shape == (1, *shape), f"{where}: n_samples=1 gave shape {one.shape}")

    # -- batches ----------------------------------------------------------------------------
    other = tiny_observed_map(shape, seed + 1)
    many = predictor.predict_many([obs, other], n_samples=n_samples,
                                  generator=np.random.default_rng(seed))
    _require(many.shape == (2, n_samples, *shape),
             f"{where}: predict_many() returned shape {many.shape}, expected "
             f"{(2, n_samples, *shape)}")
    _require(bool((many[1][:, other == OCCUPIED] == 1.0).all()
                  and (many[1][:, other == FREE] == 0.0).all()),
             f"{where}: predict_many() does not restore the observed cells of every map")
    stacked = predictor.predict_many(np.stack([obs, other]), n_samples=n_samples,
                                     generator=np.random.default_rng(seed))
    _require(isinstance(stacked, np.ndarray) and stacked.shape == many.shape
             and bool(np.allclose(stacked, many, atol=1e-5)),
             f"{where}: predict_many() of a uint8 [B, H, W] array differs from predict_many() "
             "of the list of its maps")
    if not cls.stochastic:
        single = predictor.predict(other, n_samples=n_samples)
        _require(bool(np.allclose(many[1], single, atol=1e-5)),
                 f"{where}: predict_many() disagrees with predict() on the same map")

    # -- limits -----------------------------------------------------------------------------
    try:
        predictor.predict(np.full((limit + 1, 8), UNKNOWN, np.uint8))
    except ValueError:
        pass
    else:
        raise PredictorCheckError(
            f"{where}: a map of {limit + 1} cells (larger than max_scale x resolution = "
            f"{limit}) was accepted; the base class refuses it unless predict_many is overridden"
        )

    # -- checkpoints ------------------------------------------------------------------------
    if round_trip:
        from genexplore.predictors.registry import is_predictor_name, predictor_class

        if cls.name != "default" and is_predictor_name(cls.name):
            owner = predictor_class(cls.name)
            _require(owner is cls,
                     f"{where}: the name {cls.name!r} is registered to {owner.__module__}."
                     f"{owner.__qualname__}, so its checkpoints would load as that; give the family "
                     "a name of its own (register_predictor refuses a taken name unless replace=True)")
        with tempfile.TemporaryDirectory(prefix="check-predictor-") as tmp:
            folder = predictor.save_pretrained(Path(tmp) / "ckpt")
            try:
                loaded = MapPredictor.from_pretrained(folder)
            except ValueError as exc:
                raise PredictorCheckError(
                    f"{where}: MapPredictor.from_pretrained could not load what save_pretrained "
                    f"wrote ({exc}); register the family under its name (register_predictor or "
                    "the 'genexplore.predictors' entry point)"
                ) from None
            _require(type(loaded) is cls, f"{where}: from_pretrained built a {type(loaded).__name__}")
            _require(loaded.config == predictor.config,
                     f"{where}: the reloaded config differs: {loaded.config!r}")
            reloaded = loaded.predict(obs, n_samples=n_samples,
                                      generator=np.random.default_rng(seed))
            _require(bool(np.allclose(reloaded, out, atol=1e-5)),
                     f"{where}: the reloaded predictor predicts differently (max difference "
                     f"{float(np.abs(reloaded - out).max()):.3g})")
    return predictor


def _torch_generator(seed: int):
    """A torch CPU generator when torch is installed (it is for every learned family), else
    False (the check is skipped)."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return False
    g = torch.Generator()
    g.manual_seed(seed)
    return g
