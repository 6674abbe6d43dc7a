"""The one plug-in registry: register, refuse a taken name, lazy targets, entry points."""

from __future__ import annotations

import pytest

from genexplore.core.errors import InputError
from genexplore.core.registry import Registry


def test_register_get_names_and_refusals():
    reg: Registry[object] = Registry("widget")
    a, b = object(), object()
    reg.register("a", a)
    reg.register("a", a)  # the same object again is a no-op
    assert reg.get("a") is a and reg.names() == ("a",) and "a" in reg and "b" not in reg
    with pytest.raises(InputError, match="widget 'a' is already registered"):
        reg.register("a", b)
    reg.register("a", b, replace=True)
    assert reg.get("a") is b
    with pytest.raises(InputError, match=r"unknown widget 'zz'; allowed: a"):
        reg.get("zz")
    with pytest.raises(InputError, match="non-empty string"):
        reg.register("", a)
    with pytest.raises(InputError, match="unknown widget 5"):
        reg.check(5)


def test_lazy_targets_import_on_first_get():
    reg: Registry[object] = Registry("thing")
    reg.register("join", "os.path:join")
    assert reg.target("join") == "os.path:join"
    import os.path

    assert reg.get("join") is os.path.join
    reg.register("broken", "genexplore.no_such_module:X")
    with pytest.raises(InputError, match="cannot be imported"):
        reg.get("broken")
    with pytest.raises(InputError, match="'module:attr'"):
        reg.register("bad", "no colon")


def test_entry_points_are_read_once_and_builtins_win(monkeypatch):
    import importlib.metadata as md

    class EP:
        def __init__(self, name, value):
            self.name, self.value = name, value

    calls = []

    def fake(group):
        calls.append(group)
        return [EP("plug", "os.path:basename"), EP("a", "os.path:dirname"), EP("junk", "nocolon")]

    monkeypatch.setattr(md, "entry_points", fake)
    reg: Registry[object] = Registry("gadget", entry_point_group="genexplore.gadgets")
    reg.register("a", "os.path:join")
    assert reg.names() == ("a", "plug")
    import os.path

    assert reg.get("a") is os.path.join and reg.get("plug") is os.path.basename
    assert calls == ["genexplore.gadgets"]
