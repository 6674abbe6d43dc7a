"""The predictor interface, checked on a tiny member of each of the five families."""

import json

import numpy as np
import pytest

from genexplore.core.errors import DataError
from genexplore.predictors import available_predictors, load_predictor, make_predictor
from genexplore.predictors.base import MapPredictor
from genexplore.predictors.lama import LamaPredictor
from genexplore.predictors.prior import PriorPredictor
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from tests.helpers.predictors import PLUGIN_TARGET, TINY_FAMILIES, TINY_LAMA, install_fake_plugins

FAMILIES = ("prior", "lama", "repaint", "ldm", "sd")


def test_every_built_in_family_is_covered():
    assert set(FAMILIES) == set(TINY_FAMILIES) == set(available_predictors()) - {"default"}


@pytest.fixture(params=FAMILIES)
def predictor(request, make_tiny):
    return make_tiny(request.param)


@pytest.mark.parametrize("shape", [(40, 40), (30, 50), (50, 23), (8, 8), (64, 64)])
def test_shapes_and_observed_cells_restored(predictor, shape):
    rng = np.random.default_rng(sum(shape))
    cells = rng.choice([UNKNOWN, FREE, OCCUPIED], size=shape, p=[0.5, 0.35, 0.15]).astype(np.uint8)
    out = predictor.predict(cells, n_samples=3, generator=np.random.default_rng(0))
    assert out.shape == (3, *shape) and out.dtype == np.float32
    assert np.all((out >= 0) & (out <= 1))
    assert np.all(out[:, cells == OCCUPIED] == 1.0)
    assert np.all(out[:, cells == FREE] == 0.0)


def test_predict_many_matches_predict(predictor):
    rng = np.random.default_rng(5)
    maps = [rng.integers(0, 3, size=(40, 40)).astype(np.uint8) for _ in range(3)]
    many = predictor.predict_many(maps, generator=4)
    assert many.shape == (3, 1, 40, 40)
    if not predictor.stochastic:  # a stochastic family draws one batch of noise for all maps
        for m, got in zip(maps, many):
            np.testing.assert_allclose(predictor.predict(m), got, atol=1e-6)
    np.testing.assert_allclose(predictor.predict_many(np.stack(maps), generator=4), many,
                               atol=1e-6)


def test_same_generator_same_maps(predictor):
    cells = np.random.default_rng(3).integers(0, 3, size=(30, 20)).astype(np.uint8)
    a = predictor.predict(cells, n_samples=2, generator=np.random.default_rng(9))
    b = predictor.predict(cells, n_samples=2, generator=np.random.default_rng(9))
    np.testing.assert_array_equal(a, b)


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


def test_map_larger_than_the_model_handles_is_refused(predictor):
    with pytest.raises(ValueError, match="larger than"):
        predictor.predict(np.zeros((65, 20), np.uint8))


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


def test_round_trip_identical_outputs(tmp_path, predictor):
    cells = np.random.default_rng(2).integers(0, 3, size=(40, 40)).astype(np.uint8)
    predictor.save_pretrained(tmp_path / "ckpt", note="test")
    loaded = MapPredictor.from_pretrained(tmp_path / "ckpt")
    assert type(loaded) is type(predictor) and loaded.config == predictor.config
    assert loaded.card["note"] == "test"
    np.testing.assert_array_equal(loaded.predict(cells, generator=1),
                                  predictor.predict(cells, generator=1))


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


def test_checkpoint_of_another_model_is_refused(tmp_path):
    make_predictor("prior", resolution=32).save_pretrained(tmp_path / "prior")
    with pytest.raises(ValueError, match="holds a 'prior' predictor, not 'lama'"):
        LamaPredictor.from_pretrained(tmp_path / "prior")
    with pytest.raises(ValueError, match="not 'lama'"):
        MapPredictor.from_pretrained(tmp_path / "prior", expect="lama")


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
