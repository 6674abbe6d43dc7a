"""Predictor registry: names to classes (imported lazily) and to shipped checkpoints."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from genexplore.errors import InputError

# name -> "module:Class"; classes are imported only when asked for.
_REGISTRY: dict[str, str] = {
    "prior": "genexplore.predictors.prior:PriorPredictor",
    "lama": "genexplore.predictors.lama:LamaPredictor",
    "repaint": "genexplore.predictors.repaint:RePaintPredictor",
    "ldm": "genexplore.predictors.ldm:LatentDiffusionPredictor",
    "sd": "genexplore.predictors.sd:StableDiffusionPredictor",
}

#: The predictor that ``"default"`` resolves to (see the model cards in checkpoints/).
DEFAULT_PREDICTOR = "lama"

_CHECKPOINT_ROOT = Path(__file__).resolve().parent.parent / "checkpoints"


#: Installed packages add predictor families under this entry-point group, e.g. in their
#: pyproject.toml: ``[project.entry-points."genexplore.predictors"] mine = "pkg.mod:MyPredictor"``.
#: They are looked up the first time a name is not built in, so the CLI can load them too.
ENTRY_POINT_GROUP = "genexplore.predictors"
_entry_points_loaded = False


def register_predictor(name: str, target: str) -> None:
    """Register ``"module:Class"`` under ``name`` (for plug-ins in this process)."""
    if ":" not in target:
        raise InputError(f"predictor target must be 'module:Class', got {target!r}")
    _REGISTRY[name] = target


def _load_entry_points() -> None:
    """Add the installed plug-ins of :data:`ENTRY_POINT_GROUP` (built-in names win)."""
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ":" in ep.value:
            _REGISTRY.setdefault(ep.name, ep.value)


def available_predictors() -> list[str]:
    _load_entry_points()
    return sorted(_REGISTRY) + ["default"]


def _resolve_name(name: str) -> str:
    if name == "default":
        return DEFAULT_PREDICTOR
    _load_entry_points()  # once per process; a no-op after that
    if name not in _REGISTRY:
        raise InputError(
            f"unknown predictor {name!r}; allowed: {', '.join(available_predictors())}"
        )
    return name


def predictor_class(name: str):
    """The class registered under ``name`` (imports its module)."""
    module, _, cls = _REGISTRY[_resolve_name(name)].partition(":")
    return getattr(importlib.import_module(module), cls)


def shipped_checkpoint(name: str) -> Path | None:
    """The folder of the checkpoint shipped for ``name``, or None if none ships."""
    path = _CHECKPOINT_ROOT / _resolve_name(name)
    return path if (path / "config.json").is_file() else None


def make_predictor(name: str, config: Any = None, **overrides: Any):
    """A fresh (untrained, for learned families) predictor of family ``name``."""
    cls = predictor_class(name)
    if config is None:
        config = cls.config_class(**overrides)
    elif overrides:
        raise InputError("pass either a config or keyword overrides, not both")
    return cls(config)


def load_predictor(name_or_path: str | Path, **kwargs: Any):
    """A ready predictor: a family name (its shipped checkpoint), ``"default"``, or a folder.

    ``prior`` needs no checkpoint.  A learned family without a shipped checkpoint raises
    ``FileNotFoundError`` naming what is missing.
    """
    from genexplore.predictors.base import MapPredictor

    text = str(name_or_path)
    _load_entry_points()
    if text in _REGISTRY or text == "default":
        name = _resolve_name(text)
        cls = predictor_class(name)
        if not cls.requires_checkpoint:
            return make_predictor(name)
        ckpt = shipped_checkpoint(name)
        if ckpt is None:
            raise FileNotFoundError(
                f"no shipped checkpoint for predictor {name!r} (expected "
                f"{_CHECKPOINT_ROOT / name}/config.json); train one with "
                f"'genexplore predictor train --model {name}' or pass a checkpoint folder"
            )
        return MapPredictor.from_pretrained(ckpt, **kwargs)
    path = Path(text)
    if not path.exists():
        message = (f"unknown predictor {text!r}: neither a predictor name "
                   f"({', '.join(available_predictors())}) nor an existing checkpoint folder")
        if len(path.parts) == 1:  # a bare word: most likely a mistyped name
            raise InputError(message)
        raise FileNotFoundError(message)
    return MapPredictor.from_pretrained(path, **kwargs)
