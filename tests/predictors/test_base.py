"""The predictor interface beyond the conformance check (tests/predictors/test_checker.py runs
that on a tiny member of every family): every family is covered, bad grids and arguments are
refused, the registry and its plug-ins, and checkpoints that do not load."""

import json

import numpy as np
import pytest

from genexplore.core.errors import DataError
from genexplore.predictors import available_predictors, load_predictor, make_predictor
from genexplore.predictors.base import MapPredictor
from genexplore.predictors.lama import LamaPredictor
from genexplore.predictors.prior import PriorPredictor
from genexplore.predictors.registry import predictor_class
from genexplore.world.grid import OCCUPIED, UNKNOWN, OccupancyGrid
from tests.helpers.predictors import PLUGIN_TARGET, TINY_FAMILIES, TINY_LAMA, install_fake_plugins
from tests.helpers.registries import scratch_registry

FAMILIES = ("prior", "lama", "maskgit", "repaint", "ldm", "sd")


def test_every_built_in_family_is_covered():
    from genexplore.predictors.registry import SHIPPED_VARIANTS

    assert set(FAMILIES) == set(TINY_FAMILIES) == set(available_predictors()) - {"default"} - set(SHIPPED_VARIANTS)


def test_a_shipped_variant_is_a_name_for_a_checkpoint_of_its_family():
    from genexplore.predictors import register_predictor
    from genexplore.predictors.lama import LamaPredictor
    from genexplore.predictors.registry import SHIPPED_VARIANTS, is_predictor_name, shipped_checkpoint

    assert SHIPPED_VARIANTS["lama-indoor"] == "lama"
    assert is_predictor_name("lama-indoor") and "lama-indoor" in available_predictors()
    assert predictor_class("lama-indoor") is LamaPredictor
    assert shipped_checkpoint("lama-indoor").name == "lama-indoor"
    with pytest.raises(ValueError, match="name of a shipped 'lama' checkpoint"):
        register_predictor("lama-indoor", "x.y:Z")


@pytest.fixture(params=FAMILIES)
def predictor(request, make_tiny):
    return make_tiny(request.param)


def test_all_unknown_map_still_gets_a_prediction(predictor):
    out = predictor.predict(OccupancyGrid.full((40, 40)))
    assert out.shape == (1, 40, 40) and np.isfinite(out).all()


@pytest.mark.parametrize("bad, match", [
    (np.zeros((10, 10), np.float32), "dtype"),
    (np.full((10, 10), np.nan), "NaN"),
    (np.zeros((2, 10, 10), np.uint8), "2-D"),
    (np.zeros((0, 10), np.uint8), "empty"),
    (np.full((10, 10), 3, np.uint8), "value 3"),
    ([[0, 1], [1, 0]], "numpy array"),
])
def test_bad_grids_are_refused(predictor, bad, match):
    with pytest.raises(ValueError, match=match):
        predictor.predict(bad)


def test_map_larger_than_the_model_handles_is_refused_saying_why():
    # that every family refuses it is the conformance check's rule; the message is the base's
    with pytest.raises(ValueError, match=r"map of 65x20 cells is larger than this 'prior' model "
                                         r"handles \(64 cells = 2.0 x its 32-pixel input\)"):
        make_predictor("prior", resolution=32).predict(np.zeros((65, 20), np.uint8))


@pytest.mark.parametrize("kw, match", [(dict(n_samples=0), "n_samples"),
                                       (dict(n_samples=True), "n_samples"),
                                       (dict(generator="seed"), "generator")])
def test_bad_arguments(predictor, kw, match):
    with pytest.raises(ValueError, match=match):
        predictor.predict(np.zeros((10, 10), np.uint8), **kw)


def test_mixed_shapes_in_one_batch_refused(predictor):
    with pytest.raises(ValueError, match="one shape"):
        predictor.predict_many([np.zeros((10, 10), np.uint8), np.zeros((12, 10), np.uint8)])


def test_registry_names_and_unknown_name():
    names = available_predictors()
    assert {"prior", "lama", "default"} <= set(names)
    with pytest.raises(ValueError, match="unknown predictor 'nope'.*allowed"):
        make_predictor("nope")
    with pytest.raises(ValueError, match="unknown predictor 'nope': neither"):
        load_predictor("nope")
    with pytest.raises(FileNotFoundError, match="neither"):
        load_predictor("no/such/folder")


def test_installed_plugins_load_through_entry_points(monkeypatch):
    from genexplore.predictors import registry

    asked = install_fake_plugins(monkeypatch, {"myprior": PLUGIN_TARGET, "lama": PLUGIN_TARGET})
    assert isinstance(load_predictor("myprior"), PriorPredictor)  # found on first use
    assert "myprior" in available_predictors() and asked == [registry.ENTRY_POINT_GROUP]
    assert registry.predictor_class("lama").__name__ == "LamaPredictor"  # built-ins win


class _HalfPrior(PriorPredictor):
    """A plug-in family: unknown cells are half occupied (importable, for the lazy target)."""

    name = "halfprior"

    def _inpaint(self, images, masks, n_samples, generator):
        return np.full((len(images), n_samples, *images.shape[1:]), 0.5, np.float32)


def test_register_predictor_refuses_a_taken_name_and_a_plugin_loads_by_name(monkeypatch, tmp_path):
    from genexplore.core.errors import InputError
    from genexplore.predictors import check_predictor, register_predictor, registry

    scratch_registry(monkeypatch, registry.PREDICTORS)
    with pytest.raises(InputError, match="predictor 'prior' is already registered; pass replace=True"):
        register_predictor("prior", f"{__name__}:_HalfPrior")
    with pytest.raises(InputError, match="'default' is the alias"):
        register_predictor("default", f"{__name__}:_HalfPrior")
    with pytest.raises(InputError, match="'module:Class' or a class"):
        register_predictor("halfprior", 3)
    assert type(load_predictor("prior")) is PriorPredictor
    register_predictor("halfprior", f"{__name__}:_HalfPrior")
    register_predictor("halfprior", f"{__name__}:_HalfPrior")  # the same target again is a no-op
    assert "halfprior" in available_predictors()
    p = load_predictor("halfprior")
    assert type(p) is _HalfPrior and type(make_predictor("halfprior")) is _HalfPrior
    cells = np.full((6, 6), UNKNOWN, np.uint8)
    cells[0, 0] = OCCUPIED
    out = p.predict(cells)
    assert out[0, 0, 0] == 1.0 and out[0, 3, 3] == 0.5
    check_predictor("halfprior")  # the conformance check's round trip goes through the registry
    p.save_pretrained(tmp_path / "ckpt")
    assert type(load_predictor(tmp_path / "ckpt")) is _HalfPrior
    register_predictor("prior", _HalfPrior, replace=True)  # a class itself, replacing a built-in
    assert registry.predictor_class("prior") is _HalfPrior and type(load_predictor("prior")) is _HalfPrior


def test_non_finite_weights_are_refused_at_load(tmp_path, predictor):
    import torch
    from safetensors.torch import load_file, save_file

    folder = predictor.save_pretrained(tmp_path / "ckpt")
    if not predictor.requires_checkpoint:
        return
    state = load_file(str(folder / "model.safetensors"))
    key = next(k for k, v in state.items() if v.is_floating_point())
    state[key] = torch.full_like(state[key], float("nan"))
    save_file(state, str(folder / "model.safetensors"))
    with pytest.raises(DataError, match=f"weight '{key}' holds .* non-finite"):
        MapPredictor.from_pretrained(folder)


@pytest.mark.parametrize("name", FAMILIES)
def test_checkpoint_of_another_family_is_refused(tmp_path, name):
    other = "lama" if name == "prior" else "prior"
    folder = make_predictor(other, **TINY_FAMILIES[other]).save_pretrained(tmp_path / other)
    with pytest.raises(ValueError, match=f"holds a '{other}' predictor, not '{name}'"):
        predictor_class(name).from_pretrained(folder)
    with pytest.raises(ValueError, match=f"not '{name}'"):
        MapPredictor.from_pretrained(folder, expect=name)


def test_mismatched_weights_and_broken_checkpoints(tmp_path):
    make_predictor("lama", **TINY_LAMA).save_pretrained(tmp_path / "a")
    cfg = json.loads((tmp_path / "a" / "config.json").read_text())
    cfg["config"]["base_channels"] = 8  # weights no longer fit the config
    (tmp_path / "a" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match="weights do not match"):
        MapPredictor.from_pretrained(tmp_path / "a")
    with pytest.raises(FileNotFoundError, match="not found"):
        MapPredictor.from_pretrained(tmp_path / "missing")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        MapPredictor.from_pretrained(tmp_path / "b")
    cfg["config"]["bogus_option"] = 1
    (tmp_path / "a" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match="bogus_option"):
        MapPredictor.from_pretrained(tmp_path / "a")
    (tmp_path / "a" / "model.safetensors").unlink()
    del cfg["config"]["bogus_option"]
    (tmp_path / "a" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(FileNotFoundError, match="model.safetensors"):
        MapPredictor.from_pretrained(tmp_path / "a")


def test_prior_and_lama_classes_registered():
    assert isinstance(make_predictor("prior"), PriorPredictor)
    assert isinstance(make_predictor("lama", **TINY_LAMA), LamaPredictor)


def test_auto_chooses_the_indoor_checkpoint_only_for_buildings():
    from genexplore.predictors.registry import INDOOR_PREDICTOR, predictor_for_maps
    from genexplore.world.floorplan import FloorPlanConfig, floorplan_from_seed
    from genexplore.world.town import TownConfig, town_from_seed

    plan = floorplan_from_seed(1, FloorPlanConfig(width_m=(12.0, 19.0), height_m=(8.0, 14.0))).grid
    town = town_from_seed(1, TownConfig(size_m=(30.0, 30.0), n_buildings=(2, 3))).grid
    assert predictor_for_maps([plan]) == INDOOR_PREDICTOR == "lama-indoor"
    assert predictor_for_maps([town]) == "default"
    assert predictor_for_maps([plan, town]) == "default"  # a mix gets the towns' default
    opened = plan.cells.copy()
    opened[0, 5] = 1  # one free cell on the edge: not walled all round
    assert predictor_for_maps([opened]) == "default" and predictor_for_maps([]) == "default"
    # but a map of fine cells is a building whatever its edge (real plans can have free space around)
    from genexplore.world.grid import OccupancyGrid

    assert predictor_for_maps([OccupancyGrid(opened, 0.1)]) == INDOOR_PREDICTOR
    assert predictor_for_maps([OccupancyGrid(opened, 0.5)]) == "default"
