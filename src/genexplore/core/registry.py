"""One plug-in convention: a :class:`Registry` per kind of plug-in.

Predictors, rewards, uncertainty signals, allocators and planners are each found by name in a
registry of their own.  Every registry behaves the same way:

* ``register(name, obj)`` adds a plug-in for this process; a name that is taken is refused
  unless ``replace=True`` (registering the very same object again is a no-op), so two plug-ins
  cannot shadow each other by accident;
* an entry may be the object itself or a ``"module:attr"`` string that is imported the first
  time it is asked for, so a registry of heavy classes (torch models) costs nothing to import;
* ``names()`` lists what is registered, ``get(name)`` returns it or raises one
  :class:`~genexplore.core.errors.InputError` line that names the kind and the allowed names;
* an optional entry-point group lets installed packages add plug-ins
  (``[project.entry-points."genexplore.predictors"] mine = "pkg.mod:Mine"``); it is read the
  first time a name is missing or the names are listed, and built-in names win.
"""

from __future__ import annotations

import importlib
from typing import Any, Generic, Iterator, TypeVar

from genexplore.core.errors import InputError

T = TypeVar("T")


def _is_target(value: Any) -> bool:
    return isinstance(value, str) and value.count(":") == 1 and all(value.split(":"))


class Registry(Generic[T]):
    """Names to plug-ins of one ``kind`` (``"predictor"``, ``"reward"``, ...)."""

    def __init__(self, kind: str, *, entry_point_group: str | None = None) -> None:
        self.kind = kind
        self.entry_point_group = entry_point_group
        self._entries: dict[str, Any] = {}
        self._loaded: dict[str, T] = {}
        self._entry_points_read = entry_point_group is None

    # -- adding ---------------------------------------------------------------------------
    def register(self, name: str, obj: T | str, *, replace: bool = False) -> None:
        """Add ``obj`` (or a lazy ``"module:attr"`` target) under ``name``.

        Raises :class:`InputError` when ``name`` is not a non-empty string, or is taken by
        another plug-in and ``replace`` is False.
        """
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if isinstance(obj, str) and not _is_target(obj):
            raise InputError(f"{self.kind} target must be 'module:attr', got {obj!r}")
        old = self._entries.get(name)
        if old is not None and old is not obj and old != obj and not replace:
            raise InputError(f"{self.kind} {name!r} is already registered; pass replace=True to replace it")
        self._entries[name] = obj
        self._loaded.pop(name, None)

    def _read_entry_points(self) -> None:
        if self._entry_points_read:
            return
        self._entry_points_read = True
        from importlib.metadata import entry_points

        for ep in entry_points(group=self.entry_point_group):
            if _is_target(ep.value):
                self._entries.setdefault(ep.name, ep.value)

    # -- looking up -----------------------------------------------------------------------
    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order (entry points last)."""
        self._read_entry_points()
        return tuple(self._entries)

    def __contains__(self, name: object) -> bool:
        if name not in self._entries:
            self._read_entry_points()
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    def target(self, name: str) -> T | str:
        """What ``name`` was registered with (a lazy target stays a string)."""
        self.check(name)
        return self._entries[name]

    def check(self, name: Any) -> str:
        """``name`` if it is registered, else one :class:`InputError` line with the allowed names."""
        if not isinstance(name, str) or name not in self:
            raise InputError(f"unknown {self.kind} {name!r}; allowed: {', '.join(self.names())}")
        return name

    def get(self, name: str) -> T:
        """The plug-in registered as ``name`` (a lazy target is imported now, once)."""
        self.check(name)
        if name in self._loaded:
            return self._loaded[name]
        entry = self._entries[name]
        if isinstance(entry, str):
            module, attr = entry.split(":")
            try:
                obj = getattr(importlib.import_module(module), attr)
            except (ImportError, AttributeError) as exc:
                raise InputError(f"{self.kind} {name!r} points at {entry!r}, which cannot be imported: {exc}") from None
        else:
            obj = entry
        self._loaded[name] = obj
        return obj

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, names={list(self._entries)})"
