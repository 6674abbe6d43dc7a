"""Temperature scaling: the fit recovers a known temperature, lama applies it, main runs."""

import json
import math

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.predictors.calibration import (
    fit_temperature,
    main,
    nll,
    snapshot_logits,
    unknown_cell_calibration,
    with_temperature,
)
from genexplore.predictors.lama import LamaConfig
from tests.helpers.predictors import TINY_LAMA


def test_nll_known_values():
    assert math.isclose(nll(np.array([0.0]), np.array([1.0])), math.log(2))
    # logit 2, target 1: -log sigmoid(2); at T = 2 it is -log sigmoid(1)
    assert math.isclose(nll(np.array([2.0]), np.array([1.0])), math.log1p(math.exp(-2)))
    assert math.isclose(nll(np.array([2.0]), np.array([1.0]), 2.0), math.log1p(math.exp(-1)))


def test_fit_recovers_the_temperature_that_made_the_labels():
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 4.0, 200_000)
    for true_t in (0.5, 2.5):
        labels = (rng.random(z.size) < 1 / (1 + np.exp(-z / true_t))).astype(float)
        t = fit_temperature(z, labels)
        assert abs(t - true_t) / true_t < 0.05
        assert nll(z, labels, t) <= nll(z, labels, 1.0)
    with pytest.raises(InputError):
        fit_temperature(np.zeros(3), np.zeros(4))
    with pytest.raises(InputError):
        fit_temperature(np.zeros(3), np.full(3, 2.0))


def test_lama_temperature_scales_logits_keeps_decisions_and_round_trips(tiny_lama, tmp_path):
    from genexplore.predictors.base import MapPredictor
    from genexplore.world.grid import FREE, UNKNOWN

    assert LamaConfig().temperature == 1.0
    with pytest.raises(InputError, match="temperature"):
        LamaConfig(temperature=0.0)
    cells = np.full((32, 32), UNKNOWN, np.uint8)
    cells[:10] = FREE
    p1 = tiny_lama.predict(cells)[0].astype(np.float64)
    hot = with_temperature(tiny_lama, 2.0)
    p2 = hot.predict(cells)[0].astype(np.float64)
    assert tiny_lama.config.temperature == 1.0 and hot.model is tiny_lama.model
    unknown = cells == UNKNOWN
    # map side == resolution: decoding is the identity, so p2 = sigmoid(logit(p1) / 2)
    lg = np.log(p1[unknown] / (1 - p1[unknown]))
    assert np.allclose(p2[unknown], 1 / (1 + np.exp(-lg / 2)), atol=1e-5)
    assert np.array_equal(p1 > 0.5, p2 > 0.5)
    assert np.all(p2[~unknown] == 0.0)
    hot.save_pretrained(tmp_path / "hot")
    loaded = MapPredictor.from_pretrained(tmp_path / "hot")
    assert loaded.config.temperature == 2.0
    assert np.allclose(loaded.predict(cells)[0], p2, atol=1e-6)
    # a checkpoint written before the field existed loads with temperature 1
    cfg = json.loads((tmp_path / "hot" / "config.json").read_text())
    del cfg["config"]["temperature"]
    (tmp_path / "hot" / "config.json").write_text(json.dumps(cfg))
    assert MapPredictor.from_pretrained(tmp_path / "hot").config.temperature == 1.0


def test_logits_calibration_and_main_on_a_tiny_store(tiny_store, tmp_path, capsys):
    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors import make_predictor

    store = SnapshotStore.open(tiny_store)
    snaps, truths = store.read("test", store.index("test")[:4])
    lama = make_predictor("lama", **TINY_LAMA)
    z, t = snapshot_logits(lama, snaps, truths, batch_size=3)
    assert z.shape == t.shape and z.size > 0 and np.all((t >= 0) & (t <= 1))
    c = unknown_cell_calibration(lama, snaps, truths)
    assert c["n"] == int((snaps == 0).sum()) and 0.0 <= c["ece"] <= 1.0
    lama.save_pretrained(tmp_path / "ckpt")
    report = main(["--data", str(tiny_store), "--model", str(tmp_path / "ckpt")])
    assert report["fit_maps"] == 1 and report["eval_maps"] == 2
    assert report["nll_fit_after"] <= report["nll_fit_before"] + 1e-12
    assert 0.05 <= report["temperature"] <= 20.0
    assert json.loads(capsys.readouterr().out)["temperature"] == report["temperature"]
    for cells in ("unknown", "unknown_observable"):
        e = report["ece_eval"][cells]
        lo, hi = e["after_minus_before_95ci"]
        assert lo <= hi and set(e["per_level"]) == {"0.20", "0.35", "0.50", "0.65", "0.80"}
    assert report["ece_eval"]["unknown_observable"]["n_cells"] < report["ece_eval"]["unknown"]["n_cells"]


def test_bootstrap_of_identical_results_is_zero():
    from genexplore.predictors.calibration import bootstrap_ece_difference
    from genexplore.uncertainty.scores import calibration

    rng = np.random.default_rng(1)
    res = [calibration(rng.random(20), rng.random(20) < 0.5, np.ones(20, bool)) for _ in range(6)]
    assert bootstrap_ece_difference(res, res, np.array([0, 0, 1, 1, 2, 2]), n_boot=50) == (0.0, 0.0)
    worse = [calibration(np.full(20, 0.99), np.zeros(20, bool), np.ones(20, bool))] * 6
    lo, hi = bootstrap_ece_difference(res, worse, np.array([0, 0, 1, 1, 2, 2]), n_boot=50)
    assert lo > 0
