"""The conformance check passes on every registered family (the one test of the predictor
interface that every family must pass: shapes, dtype, observed cells restored, determinism
for a generator, batches, size limit, save/load round trip), and catches broken plug-ins; a
plug-in's checkpoint folder loads in a fresh process through its entry point."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass

import numpy as np
import pytest

from genexplore.predictors import (
    PredictorCheckError,
    available_predictors,
    check_predictor,
    load_predictor,
    register_predictor,
    registry,
)
from genexplore.predictors.base import MapPredictor
from genexplore.predictors.checker import PredictorCheckWarning, tiny_observed_map
from genexplore.predictors.prior import PriorConfig
from genexplore.world.grid import FREE, OCCUPIED
from tests.helpers.predictors import TINY_FAMILIES
from tests.helpers.registries import scratch_registry

#: Observed-map shapes checked beside the checker's default (a non-square map a little smaller
#: than the model input): the smallest map, a map taller than the 32-pixel models' input and
#: narrower than it, and one as wide as every tiny model accepts (``resolution x max_scale``
#: = 64) and taller than the 16-pixel models' input.
SHAPES = ((8, 8), (50, 23), (30, 64))


@pytest.mark.filterwarnings("error::genexplore.predictors.checker.PredictorCheckWarning")
# lama-indoor is a shipped checkpoint of lama (tested in test_shipped.py), not a family of its own
@pytest.mark.parametrize("name", sorted(set(available_predictors()) - {"default", "lama-indoor"}))
def test_every_registered_family_conforms(name, make_tiny, tmp_path):
    """Every rule of the checker, on a tiny member of the family; a built-in family's doubts
    (stochastic samples that never differ) are errors here."""
    if name not in TINY_FAMILIES:
        pytest.skip(f"no tiny config for the plug-in {name!r}")
    predictor = make_tiny(name)
    assert check_predictor(predictor) is predictor
    for shape in SHAPES:
        check_predictor(predictor, shape=shape, round_trip=False)
    # stricter than the checker's tolerance: a built-in family reloads bit for bit, with its card
    cells = tiny_observed_map((40, 40), seed=2)
    loaded = load_predictor(predictor.save_pretrained(tmp_path / "ckpt", note="test"))
    assert type(loaded) is type(predictor) and loaded.card["note"] == "test"
    np.testing.assert_array_equal(loaded.predict(cells, n_samples=2, generator=1),
                                  predictor.predict(cells, n_samples=2, generator=1))


def test_check_by_name_builds_the_family():
    assert check_predictor("prior", resolution=32, n_samples=3).config.resolution == 32


# -- broken plug-ins -------------------------------------------------------------------------
@dataclass(frozen=True)
class ToyConfig:
    resolution: int = 32
    max_scale: float = 2.0


class _Toy(MapPredictor):
    name = "toy_checker"
    config_class = ToyConfig
    requires_checkpoint = False

    def _inpaint(self, images, masks, n_samples, generator):
        b, s, _ = images.shape
        return np.full((b, n_samples, s, s), 0.25, np.float32)


class GlobalRandom(_Toy):
    """Draws from numpy's global state instead of the generator it is given."""

    stochastic = True

    def _inpaint(self, images, masks, n_samples, generator):
        b, s, _ = images.shape
        return np.random.random((b, n_samples, s, s)).astype(np.float32)


class Float64(_Toy):
    def predict_many(self, observed, *, n_samples=1, generator=None):
        return super().predict_many(observed, n_samples=n_samples).astype(np.float64)


class ForgetsObserved(_Toy):
    def predict_many(self, observed, *, n_samples=1, generator=None):
        cells = np.stack([np.asarray(o) for o in observed])
        return np.full((len(cells), n_samples, *cells.shape[1:]), 0.5, np.float32)


class IgnoresLimit(_Toy):
    """Restores the observed cells itself, but never checks the map's size."""

    def predict_many(self, observed, *, n_samples=1, generator=None):
        cells = np.stack([np.asarray(o) for o in observed])[:, None]
        out = np.where(cells == OCCUPIED, 1.0, np.where(cells == FREE, 0.0, 0.5))
        return np.repeat(out, n_samples, axis=1).astype(np.float32)


@pytest.fixture()
def scratch_predictors(monkeypatch):
    scratch_registry(monkeypatch, registry.PREDICTORS)


@pytest.mark.parametrize("cls, match", [
    (GlobalRandom, "equal numpy generators"),
    (Float64, "expected float32"),
    (ForgetsObserved, "observed cells are not restored"),
    (IgnoresLimit, "was accepted"),
])
def test_broken_plugins_are_caught(scratch_predictors, cls, match):
    register_predictor(cls.name, f"{__name__}:{cls.__name__}")
    with pytest.raises(PredictorCheckError, match=match):
        check_predictor(cls(ToyConfig()))


def test_an_unregistered_plugin_is_told_to_register(scratch_predictors):
    with pytest.raises(PredictorCheckError, match="register"):
        check_predictor(_Toy(ToyConfig()))
    register_predictor(_Toy.name, f"{__name__}:_Toy")
    check_predictor(_Toy(ToyConfig()))


def test_a_family_reusing_a_taken_name_is_told_so(scratch_predictors):
    class Impostor(_Toy):
        name = "prior"

    with pytest.raises(PredictorCheckError, match="'prior' is registered to .*PriorPredictor"):
        check_predictor(Impostor(ToyConfig()))


def test_stochastic_family_with_identical_samples_warns(scratch_predictors):
    class Same(_Toy):
        stochastic = True

    with pytest.warns(PredictorCheckWarning) as warned:
        check_predictor(Same(ToyConfig()), round_trip=False)
    messages = " | ".join(str(w.message) for w in warned)
    assert "its 2 samples are identical" in messages and "two different seeds" in messages


class SamplesDiffer(_Toy):
    """Not marked stochastic, but its samples differ."""

    def _inpaint(self, images, masks, n_samples, generator):
        b, s, _ = images.shape
        return np.linspace(0.2, 0.8, n_samples, dtype=np.float32)[None, :, None, None].repeat(
            b, 0).repeat(s, 2).repeat(s, 3)


class TakesAnArrayForOneMap(_Toy):
    """Treats a ``uint8 [B, H, W]`` batch as a single map."""

    def predict_many(self, observed, *, n_samples=1, generator=None):
        if isinstance(observed, np.ndarray):
            observed = [observed[0]]
        return super().predict_many(observed, n_samples=n_samples, generator=generator)


@pytest.mark.parametrize("cls, match", [
    (SamplesDiffer, "not marked stochastic but its 2 samples differ"),
    (TakesAnArrayForOneMap, r"uint8 \[B, H, W\] array differs"),
])
def test_broken_rules_before_the_round_trip_are_caught(cls, match):
    with pytest.raises(PredictorCheckError, match=match):
        check_predictor(cls(ToyConfig()), round_trip=False)


def test_stochastic_family_that_ignores_the_seed_warns():
    class FixedSeed(_Toy):
        stochastic = True

        def _inpaint(self, images, masks, n_samples, generator):
            b, s, _ = images.shape
            return np.random.default_rng(0).random((b, n_samples, s, s)).astype(np.float32)

    with pytest.warns(PredictorCheckWarning, match="two different seeds gave the same maps"):
        check_predictor(FixedSeed(ToyConfig()), round_trip=False)


# -- a plug-in's folder in a fresh process -----------------------------------------------------
def test_plugin_folder_loads_in_a_fresh_process(tmp_path):
    """An installed plug-in (a distribution with a ``genexplore.predictors`` entry point) whose
    checkpoint folder is loaded by ``MapPredictor.from_pretrained`` before anything else asked
    the registry: the entry points must be read first."""
    site = tmp_path / "site"
    (site / "toyplug-1.0.dist-info").mkdir(parents=True)
    (site / "toyplug-1.0.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: toyplug\nVersion: 1.0\n")
    (site / "toyplug-1.0.dist-info" / "entry_points.txt").write_text(
        "[genexplore.predictors]\ntoyplug = toyplug:ToyPlug\n")
    (site / "toyplug.py").write_text(textwrap.dedent('''
        from genexplore.predictors.prior import PriorPredictor

        class ToyPlug(PriorPredictor):
            name = "toyplug"
    '''))
    folder = tmp_path / "ckpt"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), *sys.path])}
    save = ("import sys; sys.path.insert(0, sys.argv[2]); from toyplug import ToyPlug; "
            "from genexplore.predictors.prior import PriorConfig; "
            "ToyPlug(PriorConfig(resolution=32)).save_pretrained(sys.argv[1])")
    subprocess.run([sys.executable, "-c", save, str(folder), str(site)], check=True, env=env)
    load = ("import sys; from genexplore.predictors.base import MapPredictor; "
            "p = MapPredictor.from_pretrained(sys.argv[1]); "
            "print(type(p).__name__, p.config.resolution)")
    out = subprocess.run([sys.executable, "-c", load, str(folder)], env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ToyPlug", "32"]
    # without the plug-in installed the folder is refused with one clear line
    bare = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", load, str(folder)], env=bare,
                         capture_output=True, text=True)
    assert out.returncode != 0 and "names unknown predictor 'toyplug'" in out.stderr


def test_base_and_registry_do_not_import_each_other():
    import ast
    from pathlib import Path

    src = Path(registry.__file__).read_text()
    imported = {node.module for node in ast.walk(ast.parse(src))
                if isinstance(node, ast.ImportFrom) and node.module}
    assert not any(m.startswith("genexplore.predictors.") for m in imported), imported
    assert PriorConfig(resolution=32)  # the families still build
