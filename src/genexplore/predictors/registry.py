"""Predictor registry: names to classes (imported lazily), to shipped checkpoints, and the one
place that decides which class a checkpoint folder holds (:func:`checkpoint_class`).

The names live in :data:`PREDICTORS`, a :class:`~genexplore.core.registry.Registry` like those of
the rewards and the uncertainty signals: built-in families are lazy ``"module:Class"`` targets,
:func:`register_predictor` adds one for this process and refuses a taken name unless
``replace=True`` (two plug-ins cannot shadow each other, nor a plug-in a built-in family, by
accident), and installed packages add families through the entry-point group
:data:`ENTRY_POINT_GROUP` (built-in names win).  ``default`` is not a registered name but an
alias of :data:`DEFAULT_PREDICTOR`, so it cannot be registered.

:func:`predictor_class` imports a family's module itself rather than through
``Registry.get``: a module that cannot be imported (a family needing an optional extra) raises
``ImportError``, which ``genexplore predictor list`` shows as "unavailable", while an unknown
name raises :class:`~genexplore.core.errors.InputError`.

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
from genexplore.core.registry import Registry

#: ``config.json``'s ``"format"`` of a predictor checkpoint folder, and the file's name.
CHECKPOINT_FORMAT = "genexplore-predictor-v1"
CONFIG_NAME = "config.json"

#: Installed packages add predictor families under this entry-point group, e.g. in their
#: pyproject.toml: ``[project.entry-points."genexplore.predictors"] mine = "pkg.mod:MyPredictor"``.
#: They are looked up the first time a name is not built in, so the CLI can load them too.
ENTRY_POINT_GROUP = "genexplore.predictors"

#: Predictor family name -> class (``"module:Class"`` targets, imported only when asked for).
PREDICTORS: Registry[type] = Registry("predictor", entry_point_group=ENTRY_POINT_GROUP)
for _name, _target in (
    ("prior", "genexplore.predictors.prior:PriorPredictor"),
    ("lama", "genexplore.predictors.lama:LamaPredictor"),
    ("maskgit", "genexplore.predictors.maskgit:MaskedDecodingPredictor"),
    ("repaint", "genexplore.predictors.repaint:RePaintPredictor"),
    ("ldm", "genexplore.predictors.ldm:LatentDiffusionPredictor"),
    ("sd", "genexplore.predictors.sd:StableDiffusionPredictor"),
):
    PREDICTORS.register(_name, _target)
del _name, _target

#: The predictor that ``"default"`` resolves to (see the model cards in checkpoints/).
DEFAULT_PREDICTOR = "lama"

#: Second shipped checkpoints of a family, by name: ``lama-indoor`` is ``lama`` trained further
#: on floor plans as well as towns (its model card in checkpoints/lama-indoor says on what and
#: how it scores).  A variant is a name for a checkpoint, not a family: it cannot be registered,
#: and its folder's ``config.json`` names the family.
SHIPPED_VARIANTS: dict[str, str] = {"lama-indoor": "lama"}

#: The predictor ``auto`` (the command line's default) chooses for a building.
INDOOR_PREDICTOR = "lama-indoor"
#: The command line's default predictor name: chosen per map by :func:`predictor_for_maps`.
AUTO_PREDICTOR = "auto"


#: A map with cells finer than this (m) counts as a building for ``auto``: indoor maps from a
#: SLAM stack or a floor plan come at 0.025-0.1 m, the towns at 0.5 m.
INDOOR_RESOLUTION_M = 0.25


def _is_building(grid: Any) -> bool:
    import numpy as np

    from genexplore.world.grid import OCCUPIED

    resolution_m = getattr(grid, "resolution_m", None)
    if resolution_m is not None and resolution_m < INDOOR_RESOLUTION_M:
        return True
    cells = np.asarray(getattr(grid, "cells", grid))
    edge = np.concatenate([cells[0], cells[-1], cells[:, 0], cells[:, -1]])
    return not bool((edge != OCCUPIED).any())


def predictor_for_maps(grids: Any) -> str:
    """The predictor ``auto`` stands for on these maps (``OccupancyGrid`` or cell arrays):
    :data:`INDOOR_PREDICTOR` when every map is a building, else ``"default"``.  A map is a
    building when its cells are finer than :data:`INDOOR_RESOLUTION_M` or it is walled all
    round (no free cell on its edge, as a floor plan at any cell size is and a town is not;
    some real plans have free space around the building, so the cell size decides for them).

    Measured on five real floor plans and 60 held-out towns (the model card of
    ``checkpoints/lama-indoor``): the towns' checkpoint is 7-13 points below predicting
    everything free on a building's unknown cells, the indoor one 1-3 points above it; on
    towns the indoor one finds almost no building.  A mix of buildings and open maps gets the
    towns' default, which is the safer of the two outdoors.
    """
    grids = list(grids)
    if not grids or not all(_is_building(g) for g in grids):
        return "default"
    return INDOOR_PREDICTOR

_CHECKPOINT_ROOT = Path(__file__).resolve().parent.parent / "checkpoints"


def register_predictor(name: str, target: str | type, *, replace: bool = False) -> None:
    """Register a predictor family under ``name`` for this process.

    ``target`` is ``"module:Class"`` (imported the first time it is asked for) or the class
    itself; its class attribute ``name`` should be ``name`` so that its checkpoint folders load
    back.  A name that is taken (a built-in family, an installed plug-in, an earlier
    registration of another target) is refused unless ``replace=True``; registering the same
    target again is a no-op.  ``default`` is the alias of :data:`DEFAULT_PREDICTOR` and cannot
    be registered.
    """
    if name in SHIPPED_VARIANTS:
        raise InputError(f"{name!r} is the name of a shipped {SHIPPED_VARIANTS[name]!r} checkpoint; "
                         "register a family under another name")
    if name == "default":
        raise InputError(f"'default' is the alias of the {DEFAULT_PREDICTOR!r} predictor; "
                         "register the family under another name")
    if not isinstance(target, (str, type)):
        raise InputError(f"predictor target must be 'module:Class' or a class, got {type(target).__name__}")
    PREDICTORS.register(name, target, replace=replace)


def available_predictors() -> list[str]:
    """The registered family names (installed plug-ins included) and the shipped variants,
    sorted, then ``default``."""
    return sorted([*PREDICTORS.names(), *SHIPPED_VARIANTS]) + ["default"]


def _resolve_name(name: str) -> str:
    """The family ``name`` stands for (``default`` resolved), or one :class:`InputError` line."""
    if name == "default":
        return DEFAULT_PREDICTOR
    if isinstance(name, str) and name in SHIPPED_VARIANTS:
        return name
    if not isinstance(name, str) or name not in PREDICTORS:  # reads the entry points once
        raise InputError(
            f"unknown predictor {name!r}; allowed: {', '.join(available_predictors())}"
        )
    return name


def predictor_class(name: str):
    """The class registered under ``name`` (imports its module; ``ImportError`` if it cannot)."""
    resolved = _resolve_name(name)
    resolved = SHIPPED_VARIANTS.get(resolved, resolved)
    target = PREDICTORS.target(resolved)
    if not isinstance(target, str):
        return target
    module, _, attr = target.partition(":")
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
    return isinstance(text, str) and (text == "default" or text in SHIPPED_VARIANTS or text in PREDICTORS)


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
    if (not isinstance(family, str) or family == "default" or family in SHIPPED_VARIANTS
            or not is_predictor_name(family)):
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
                f"{_CHECKPOINT_ROOT / name}/config.json); train one (`genexplore predictor train`) "
                f"or pass a checkpoint folder"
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
