"""Typed dataclass configs: validation helpers and JSON round trips.

Every config in genexplore is a frozen dataclass that validates itself in ``__post_init__``
and raises :class:`~genexplore.core.errors.InputError` (a ``ValueError``) naming the field, the bad
value and what is allowed.  The resolved
config is saved as JSON beside every result with :func:`save_config`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from genexplore.core.errors import InputError
from genexplore.core.fileio import atomic_write_text

T = TypeVar("T")


def _is_number(value: Any) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))


def check_number(name: str, value: Any, *, low: float | None = None, high: float | None = None,
                 finite: bool = True) -> float:
    """``value`` as a float, or :class:`InputError` when it is no real number (bool, str, NaN,
    infinite unless ``finite=False``) or lies outside ``[low, high]``.  numpy scalars pass."""
    if not _is_number(value):
        raise InputError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if v != v or (finite and not math.isfinite(v)):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    if (low is not None and v < low) or (high is not None and v > high):
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        raise InputError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return v


def check_int(name: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int (Python or numpy integer, never a bool or a float), within bounds."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        lo = "-inf" if low is None else low
        hi = "inf" if high is None else high
        raise InputError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        lo = "-inf" if low is None else low
        hi = "inf" if high is None else high
        raise InputError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return v


def check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (``>= 0`` with ``allow_zero``)."""
    v = check_number(name, value)
    if not (v >= 0 if allow_zero else v > 0):
        bound = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name} must be {bound}, got {value!r}")
    return v



def check_interval(name: str, value: Any, *, allow_zero: bool = False) -> tuple[float, float]:
    """A ``(min, max)`` pair of finite numbers with ``0 < min <= max`` (``0 <=`` with
    ``allow_zero``), as floats."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise InputError(f"{name} must be a (min, max) pair of numbers, got {value!r}")
    a = check_positive(f"{name} min", value[0], allow_zero=allow_zero)
    b = check_positive(f"{name} max", value[1], allow_zero=allow_zero)
    if a > b:
        raise InputError(f"{name} must be (min, max) with min <= max, got {value!r}")
    return a, b

def check_range(name: str, value: Any, low: float, high: float) -> float:
    """A finite number in ``[low, high]``."""
    if not _is_number(value):
        raise InputError(f"{name} must be a number in [{low}, {high}], got {value!r}")
    v = float(value)
    if not (low <= v <= high):
        raise InputError(f"{name} must be in [{low}, {high}], got {value!r}")
    return v


def check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def check_choice(name: str, value: Any, allowed: typing.Iterable[Any]) -> None:
    allowed = list(allowed)
    try:
        ok = value in allowed
    except TypeError:  # an unhashable value (a list from a JSON config) is no allowed name
        ok = False
    if not ok:
        raise InputError(f"unknown {name} {value!r}; allowed: {', '.join(map(str, allowed))}")


def check_instance(name: str, value: Any, cls: type) -> None:
    if not isinstance(value, cls):
        raise InputError(f"{name} must be a {cls.__name__}, got {type(value).__name__}")


def to_dict(config: Any) -> dict[str, Any]:
    """A JSON-ready dict of a (nested) dataclass config; tuples become lists."""
    if not dataclasses.is_dataclass(config):
        raise TypeError(f"expected a dataclass instance, got {type(config).__name__}")
    return json.loads(json.dumps(dataclasses.asdict(config), default=_json_default))


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Rebuild a (nested) dataclass config; unknown keys are refused with the allowed ones."""
    if not isinstance(data, dict):
        raise InputError(f"{cls.__name__} config must be a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise InputError(
            f"unknown {cls.__name__} option(s) {', '.join(unknown)}; allowed: {', '.join(fields)}"
        )
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        hint = hints.get(name)
        kwargs[name] = _coerce(hint, value)
    return cls(**kwargs)


def _coerce(hint: Any, value: Any) -> Any:
    if hint is None:
        return value
    if dataclasses.is_dataclass(hint) and isinstance(value, dict):
        return from_dict(hint, value)
    origin = typing.get_origin(hint)
    if origin is tuple and isinstance(value, list):
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v) for v in value)
        if args and len(args) == len(value):
            return tuple(_coerce(a, v) for a, v in zip(args, value))
        return tuple(value)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        for arg in typing.get_args(hint):
            if arg is type(None):
                if value is None:
                    return None
                continue
            if dataclasses.is_dataclass(arg) and isinstance(value, dict):
                return from_dict(arg, value)
            if typing.get_origin(arg) is tuple and isinstance(value, list):
                return _coerce(arg, value)
    return value


def save_config(path: str | Path, config: Any, **extra: Any) -> Path:
    """Write the resolved config (plus ``extra`` keys) as JSON, atomically."""
    payload = {"config": to_dict(config), **extra}
    return atomic_write_text(path, json.dumps(payload, indent=2, sort_keys=True) + "\n")


_MISSING = object()


class Difference(typing.NamedTuple):
    """One place where a stored config and the one asked for differ: a dotted ``path``
    (``config.seed``, ``splits[1].n_maps``; ``""`` for the whole value) and both values
    (:data:`MISSING` stands for a key that one side lacks)."""

    path: str
    stored: Any
    wanted: Any

    def __str__(self) -> str:
        def show(v: Any) -> str:
            return "(missing)" if v is _MISSING else repr(v)

        return f"{self.path or '<root>'}: stored {show(self.stored)}, asked {show(self.wanted)}"


MISSING = _MISSING


def config_differences(stored: Any, wanted: Any, prefix: str = "") -> list[Difference]:
    """Every place where two JSON-like values (dicts, lists, scalars) differ, by path.

    Dicts are compared key by key (sorted), lists of equal length item by item; anything else
    is one :class:`Difference` when unequal.  The one comparison behind every "resume refused"
    message (:func:`resume_refused`)."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        out: list[Difference] = []
        for key in sorted(set(stored) | set(wanted), key=str):
            path = f"{prefix}.{key}" if prefix else str(key)
            out += config_differences(stored.get(key, _MISSING), wanted.get(key, _MISSING), path)
        return out
    if isinstance(stored, list) and isinstance(wanted, list) and len(stored) == len(wanted):
        out = []
        for i, (a, b) in enumerate(zip(stored, wanted)):
            out += config_differences(a, b, f"{prefix}[{i}]")
        return out
    if stored is _MISSING or wanted is _MISSING or stored != wanted:
        return [Difference(prefix, stored, wanted)]
    return []


def resume_refused(what: str, diffs: typing.Sequence[Difference], advice: str, *, limit: int = 4) -> str:
    """The one line that refuses to resume ``what`` (a folder or file, named) because it was
    made with a different config: the first ``limit`` differences, then ``advice``."""
    shown = "; ".join(str(d) for d in diffs[:limit]) or "its format differs"
    more = f"; and {len(diffs) - limit} more" if len(diffs) > limit else ""
    return f"cannot resume {what}: it was made with a different config ({shown}{more}); {advice}"


def seeded_generator(seed: Any) -> tuple[int | tuple[int, ...], np.random.Generator]:
    """``(seed, generator)`` for a world generator's seed: a non-negative int or a tuple of
    them (``(base_seed, index)``), checked, and ``default_rng(SeedSequence(seed))``, so the towns
    and the floor plans turn a seed into a map the same way."""
    if isinstance(seed, (list, tuple)):
        seed = tuple(check_int("seed", v, 0) for v in seed)
    else:
        seed = check_int("seed", seed, 0)
    return seed, np.random.default_rng(np.random.SeedSequence(seed))
