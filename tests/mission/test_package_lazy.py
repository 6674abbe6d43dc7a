"""The mission package loads its names on first use: importing its config module (what the
CLI's help texts read) runs neither the simulation's modules nor the predictors'."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _loaded_after(code: str) -> set[str]:
    probe = f"import sys\n{code}\nprint('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)},
                         timeout=120).stdout
    return set(out.split())


def test_importing_the_config_loads_none_of_the_simulation():
    loaded = _loaded_after("import genexplore.mission.config")
    mission = {m for m in loaded if m.startswith("genexplore.mission")}
    assert mission == {"genexplore.mission", "genexplore.mission.config"}
    assert not {m for m in loaded if m.startswith("genexplore.predictors")}
    assert "pandas" not in loaded and "torch" not in loaded


def test_every_public_name_resolves_to_its_module():
    import genexplore.mission as mission

    for name in mission.__all__:
        value = getattr(mission, name)
        assert value is getattr(sys.modules[f"genexplore.mission.{mission._MODULE_OF[name]}"], name)
    assert set(dir(mission)) >= set(mission.__all__)
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        mission.nope  # noqa: B018
    from genexplore.mission import MissionConfig, run_trial  # noqa: F401  (the usual form works)
