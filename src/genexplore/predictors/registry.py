"""Predictor registry: names to classes (imported lazily), to shipped checkpoints, and the one
place that decides which class a checkpoint folder holds (:func:`checkpoint_class`).

This module imports no predictor module at import time, :mod:`genexplore.predictors.base`
included: ``base`` imports it (``MapPredictor.from_pretrained`` on the base class asks it which
family a folder holds), and :func:`load_predictor` reaches ``from_pretrained`` through the class
it resolved, so the two modules do not import each other.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from genexplore.core.errors import DataError, InputError

#: ``config.json``'s ``"format"`` of a predictor checkpoint folder, and the file's name.
CHECKPOINT_FORMAT = "genexplore-predictor-v1"
CONFIG_NAME = "config.json"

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
    resolved = _resolve_name(name)
    module, _, attr = _REGISTRY[resolved].partition(":")
    cls = getattr(importlib.import_module(module), attr, None)
    if cls is None:
        raise ImportError(f"predictor {resolved!r}: module {module} has no {attr!r}")
    return cls


def shipped_checkpoint(name: str) -> Path | None:
    """The folder of the checkpoint shipped for ``name``, or None if none ships."""
    path = _CHECKPOINT_ROOT / _resolve_name(name)
    return path if (path / "config.json").is_file() else None


def is_predictor_name(text: Any) -> bool:
    """True when ``text`` names a registered family (installed plug-ins included) or ``default``."""
    if not isinstance(text, str):
        return False
    _load_entry_points()
    return text in _REGISTRY or text == "default"


def read_checkpoint_config(folder: str | Path) -> dict[str, Any]:
    """The parsed ``config.json`` of a checkpoint folder, its format checked.

    Raises ``FileNotFoundError`` for a missing folder or file and :class:`DataError` for a
    file that is not a genexplore predictor checkpoint.
    """
    folder = Path(folder)
    cfg_path = folder / CONFIG_NAME
    if not folder.exists():
        raise FileNotFoundError(f"checkpoint folder not found: {folder}")
    if not cfg_path.is_file():
        raise FileNotFoundError(f"checkpoint {folder} has no {CONFIG_NAME}")
    from genexplore.core.fileio import read_json_file

    payload = read_json_file(cfg_path, "checkpoint config", error=DataError)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise DataError(
            f"{cfg_path} is not a genexplore predictor checkpoint (format "
            f"{payload.get('format') if isinstance(payload, dict) else None!r}, "
            f"expected {CHECKPOINT_FORMAT!r})"
        )
    if not isinstance(payload.get("config", {}), dict):
        raise DataError(f"{cfg_path}: 'config' must be a mapping of the family's options")
    return payload


def checkpoint_class(folder: str | Path, *, expect: str | None = None):
    """``(class, config payload)`` of the predictor a checkpoint folder holds.

    The one place that maps a folder to a class: its ``config.json`` names the family, which
    is looked up among the built-in names and the installed plug-ins (entry points are loaded
    first, so a plug-in's folder loads in a fresh process).  With ``expect`` a folder of
    another family is refused.  The family name is only ever looked up, never imported from
    the file, so a checkpoint cannot make genexplore import a module of its choosing.
    """
    payload = read_checkpoint_config(folder)
    family = payload.get("predictor")
    if not isinstance(family, str) or family == "default" or not is_predictor_name(family):
        raise InputError(
            f"checkpoint {folder} names unknown predictor {family!r}; known: "
            f"{', '.join(n for n in available_predictors() if n != 'default')} (a plug-in's "
            "package must be installed, or register_predictor called, before loading)"
        )
    if expect and family != expect:
        raise InputError(f"checkpoint {folder} holds a {family!r} predictor, not {expect!r}")
    return predictor_class(family), payload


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
    text = str(name_or_path)
    if is_predictor_name(text):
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
        return cls.from_pretrained(ckpt, **kwargs)
    path = Path(text)
    if not path.exists():
        message = (f"unknown predictor {text!r}: neither a predictor name "
                   f"({', '.join(available_predictors())}) nor an existing checkpoint folder")
        if len(path.parts) == 1:  # a bare word: most likely a mistyped name
            raise InputError(message)
        raise FileNotFoundError(message)
    cls, _ = checkpoint_class(path)
    return cls.from_pretrained(path, **kwargs)
