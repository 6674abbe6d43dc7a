"""A scratch state for a plug-in :class:`~genexplore.core.registry.Registry` in one test.

A test that registers, replaces or installs (through faked entry points) a plug-in calls
:func:`scratch_registry` first; ``monkeypatch`` then gives the registry back exactly as it was
(its names, its imported targets, whether its entry points were read) when the test ends, so
no test sees another's plug-ins.
"""

from __future__ import annotations

import pytest

from genexplore.core.registry import Registry


def scratch_registry(monkeypatch: pytest.MonkeyPatch, registry: Registry, *,
                     reread_entry_points: bool = False) -> Registry:
    """Let the test change ``registry`` freely; with ``reread_entry_points`` its entry-point
    group is read again on the next lookup (through whatever ``entry_points`` is then)."""
    monkeypatch.setattr(registry, "_entries", dict(registry._entries))
    monkeypatch.setattr(registry, "_loaded", dict(registry._loaded))
    read = registry._entry_points_read and not (reread_entry_points and registry.entry_point_group)
    monkeypatch.setattr(registry, "_entry_points_read", read)
    return registry
