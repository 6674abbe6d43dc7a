"""The one interface every map predictor implements.

A predictor maps a partial occupancy grid to ``n_samples`` completed maps, returned as
**per-cell occupancy probabilities** (``float32 [n_samples, H, W]`` in ``[0, 1]``; threshold at
0.5 for a binary map).  Every observed cell is restored exactly from the observation
(occupied -> 1.0, free -> 0.0).  Internally the grid is encoded as in the paper (grayscale
image: occupied 0, free 1, unknown 0.5, plus a mask with 1 = unknown) at the model's
resolution by :mod:`genexplore.predictors.encoding`, inpainted by :meth:`MapPredictor._inpaint`, and
decoded back to the grid.

Checkpoints follow the diffusers convention: ``save_pretrained(folder)`` writes
``config.json`` (family name, typed config, format) and ``model.safetensors``;
``MapPredictor.from_pretrained(folder)`` reads them back and fails clearly, naming the
folder and the problem, when they are missing or do not match.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from genexplore.core.config import check_int
from genexplore.core.errors import DataError, InputError
from genexplore.predictors.registry import CHECKPOINT_FORMAT, CONFIG_NAME, checkpoint_class
from genexplore.world.grid import OccupancyGrid, _check_cells

__all__ = ["MapPredictor", "CHECKPOINT_FORMAT", "CONFIG_NAME", "WEIGHTS_NAME", "check_generator",
           "check_finite_weights"]

WEIGHTS_NAME = "model.safetensors"


def check_finite_weights(state: dict[str, Any], source: Any) -> None:
    """Refuse a weight dict with a NaN or infinite entry, naming ``source`` and the tensor.

    Such weights (a damaged file, or a run whose training diverged) would make every
    prediction non-finite; refusing them when they are loaded says where the fault is.
    """
    for key, tensor in state.items():
        if getattr(tensor, "is_floating_point", lambda: False)():
            import torch

            if not bool(torch.isfinite(tensor).all()):
                bad = int((~torch.isfinite(tensor)).sum())
                raise DataError(
                    f"{source}: weight {key!r} holds {bad} non-finite value(s) (NaN or inf); "
                    "the file is damaged or its training diverged"
                )


def _as_cells(observed: OccupancyGrid | np.ndarray) -> np.ndarray:
    if isinstance(observed, OccupancyGrid):
        return observed.cells
    if isinstance(observed, np.ndarray) and observed.dtype.kind == "f" and np.isnan(observed).any():
        raise InputError("observed map contains NaN; expected uint8 cell states 0/1/2")
    return _check_cells(observed, "observed map")


def check_generator(generator: Any) -> None:
    """Refuse anything but None, an int seed, a numpy Generator or a torch Generator."""
    if generator is None or isinstance(generator, np.random.Generator):
        return
    if isinstance(generator, (int, np.integer)) and not isinstance(generator, bool):
        return
    if type(generator).__module__.startswith("torch") and type(generator).__name__ == "Generator":
        return
    raise InputError(
        "generator must be None, an int seed, a numpy.random.Generator or a torch.Generator, "
        f"got {type(generator).__name__}"
    )


class MapPredictor(ABC):
    """Base class of all predictor families.

    Subclasses set ``name``, ``config_class`` (a frozen dataclass with at least
    ``resolution: int``, the model's square input size in pixels, and ``max_scale``), and
    implement :meth:`_inpaint`.  Torch families also implement :meth:`state_dict` /
    :meth:`load_state_dict` (see :class:`genexplore.predictors.torch_base.TorchPredictor`).
    """

    name: ClassVar[str] = ""
    config_class: ClassVar[type] = object
    #: True when the family draws different samples for different generators.
    stochastic: ClassVar[bool] = False
    #: Families whose checkpoints may start a training run of this one (same network).
    init_from_families: ClassVar[tuple[str, ...]] = ()
    #: False for families that need no weights (``prior``).
    requires_checkpoint: ClassVar[bool] = True

    def __init__(self, config: Any) -> None:
        if not isinstance(config, self.config_class):
            raise InputError(
                f"{type(self).__name__} needs a {self.config_class.__name__}, "
                f"got {type(config).__name__}"
            )
        self.config = config

    # -- the interface ----------------------------------------------------------------------
    @property
    def resolution(self) -> int:
        return int(self.config.resolution)

    def predict(
        self,
        observed: OccupancyGrid | np.ndarray,
        *,
        n_samples: int = 1,
        generator: Any = None,
    ) -> np.ndarray:
        """Predicted maps for one partial grid: ``float32 [n_samples, H, W]`` probabilities."""
        return self.predict_many([observed], n_samples=n_samples, generator=generator)[0]

    def predict_many(
        self,
        observed: list[OccupancyGrid | np.ndarray],
        *,
        n_samples: int = 1,
        generator: Any = None,
    ) -> np.ndarray:
        """Batched :meth:`predict`: ``float32 [B, n_samples, H, W]`` (all grids one shape).

        ``observed`` is a sequence of grids (or a ``uint8 [B, H, W]`` array).
        """
        from genexplore.predictors.encoding import decode, encode

        cells = self._checked_cells(observed, n_samples, generator)
        encoded = [encode(c, self.resolution) for c in cells]
        images = np.stack([e.image for e in encoded]).astype(np.float32)
        masks = np.stack([e.mask for e in encoded]).astype(np.float32)
        probs = self._inpaint(images, masks, int(n_samples), generator)
        expected = (len(cells), int(n_samples), self.resolution, self.resolution)
        if probs.shape != expected:
            raise RuntimeError(f"{self.name} returned shape {probs.shape}, expected {expected}")
        if not np.isfinite(probs).all():
            raise RuntimeError(f"{self.name} produced non-finite probabilities")
        out = np.stack([decode(p, e, c) for p, e, c in zip(probs, encoded, cells)])
        return out.astype(np.float32, copy=False)

    def _checked_cells(
        self, observed: Any, n_samples: int, generator: Any
    ) -> list[np.ndarray]:
        """The validation of :meth:`predict_many`, apart so that a family overriding it (the
        ``prior``'s fast path) refuses the same inputs with the same messages: ``n_samples``,
        the generator, an empty batch, bad grids, mixed shapes and maps above the size limit.
        Returns the batch's ``uint8`` cell arrays (not copied)."""
        check_int("n_samples", n_samples, 1)
        check_generator(generator)
        if len(observed) == 0:
            raise InputError("predict_many needs at least one observed map")
        cells = [_as_cells(o) for o in observed]
        shapes = {c.shape for c in cells}
        if len(shapes) != 1:
            raise InputError(f"all maps in one batch must have one shape, got {sorted(shapes)}")
        shape = cells[0].shape
        limit = int(self.config.max_scale * self.resolution)
        if max(shape) > limit:
            raise InputError(
                f"map of {shape[0]}x{shape[1]} cells is larger than this {self.name!r} model "
                f"handles ({limit} cells = {self.config.max_scale} x its {self.resolution}-pixel "
                f"input); downsampling further would erase walls; crop or tile the map"
            )
        return cells

    @abstractmethod
    def _inpaint(
        self, images: np.ndarray, masks: np.ndarray, n_samples: int, generator: Any
    ) -> np.ndarray:
        """Inpaint encoded maps.

        ``images``: float32 ``[B, S, S]`` (occupied 0, free 1, unknown 0.5); ``masks``: float32
        ``[B, S, S]`` with 1 = unknown (to inpaint).  Returns occupancy probability
        ``[B, n_samples, S, S]``; known pixels need not be restored (decoding does it).
        """

    # -- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state:
            raise InputError(f"{self.name} has no weights, got {len(state)} tensors")

    def save_pretrained(self, folder: str | Path, **card: Any) -> Path:
        """Write ``config.json`` and ``model.safetensors`` into ``folder`` (atomically)."""
        from genexplore.core.config import to_dict
        from genexplore.core.fileio import atomic_path, atomic_write_text

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        state = self.state_dict()
        if state:
            from safetensors.torch import save_file

            with atomic_path(folder / WEIGHTS_NAME) as tmp:
                save_file({k: v.detach().contiguous().cpu() for k, v in state.items()}, str(tmp))
        payload = {
            "format": CHECKPOINT_FORMAT,
            "predictor": self.name,
            "config": to_dict(self.config),
            **card,
        }
        atomic_write_text(folder / CONFIG_NAME, json.dumps(payload, indent=2) + "\n")
        return folder

    @classmethod
    def from_pretrained(cls, folder: str | Path, *, expect: str | None = None, **kwargs: Any):
        """Load a predictor from a checkpoint folder written by :meth:`save_pretrained`.

        Called on the base class it builds whatever family the folder holds; called on a
        family (or with ``expect=``) it refuses a checkpoint of another family.
        """
        from genexplore.core.config import from_dict

        folder = Path(folder)
        # the registry decides which class the folder holds (installed plug-ins included)
        target, payload = checkpoint_class(folder, expect=expect or (cls.name or None))
        if not (isinstance(target, type) and issubclass(target, cls)):
            raise InputError(
                f"checkpoint {folder} holds a {payload.get('predictor')!r} predictor "
                f"({getattr(target, '__name__', target)}), which is no {cls.__name__}"
            )
        family = payload["predictor"]
        try:
            config = from_dict(target.config_class, payload.get("config", {}))
        except (TypeError, ValueError) as exc:
            raise InputError(f"checkpoint {folder}: config does not match {family!r}: {exc}") from None
        predictor = target(config, **kwargs)
        weights = folder / WEIGHTS_NAME
        if target.requires_checkpoint:
            if not weights.is_file():
                raise FileNotFoundError(f"checkpoint {folder} has no {WEIGHTS_NAME}")
            from safetensors import SafetensorError
            from safetensors.torch import load_file

            try:
                state = load_file(str(weights))
            except (SafetensorError, OSError, ValueError) as exc:
                raise DataError(f"cannot read weights {weights}: {exc}") from None
            check_finite_weights(state, weights)
            try:
                predictor.load_state_dict(state)
            except InputError as exc:  # the weights' own message names no folder
                raise InputError(f"checkpoint {folder}: {exc}") from None
        predictor.card = {k: v for k, v in payload.items() if k not in ("config",)}
        predictor.checkpoint_path = folder
        return predictor

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config!r})"
