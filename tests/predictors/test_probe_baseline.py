"""The probe baseline plug-in (benchmarks/probe_baseline.py): loss, training, loading, compare."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers.registries import scratch_registry

torch = pytest.importorskip("torch")

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "probe_baseline.py"


@pytest.fixture(scope="module")
def probe():
    from genexplore.predictors import registry

    patch = pytest.MonkeyPatch()
    scratch_registry(patch, registry.PREDICTORS)  # the plug-in registers itself on import
    spec = importlib.util.spec_from_file_location("probe_baseline", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["probe_baseline"] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("probe_baseline", None)
    patch.undo()  # leave the registry as the other tests expect


def tiny_config(probe):
    return probe.ProbeConfig(resolution=32, base_channels=8, dilations=(1, 2))


def test_default_size_is_the_probes(probe):
    p = probe.ProbePredictor(probe.ProbeConfig(), seed=0)
    assert 2.5e6 < p.n_parameters() < 2.6e6  # the probe as first measured: 2.56 M parameters


def test_loss_counts_unknown_pixels_only(probe):
    p = probe.ProbePredictor(tiny_config(probe), seed=0)
    g = torch.Generator().manual_seed(0)
    image = torch.rand(2, 1, 32, 32, generator=g)
    mask = (torch.rand(2, 1, 32, 32, generator=g) > 0.5).float()
    target = (torch.rand(2, 1, 32, 32, generator=g) > 0.5).float()
    logits = 3.0 * torch.randn(2, 1, 32, 32, generator=g)
    p.forward_logits = lambda _image, _mask: logits  # a confident net, so targets matter
    base, _ = p.training_loss({"image": image, "mask": mask, "target": target})
    known_changed = torch.where(mask > 0, target, 1.0 - target)
    same, _ = p.training_loss({"image": image, "mask": mask, "target": known_changed})
    unknown_changed = torch.where(mask > 0, 1.0 - target, target)
    other, _ = p.training_loss({"image": image, "mask": mask, "target": unknown_changed})
    assert float(same) == pytest.approx(float(base), abs=1e-6)
    assert abs(float(other) - float(base)) > 0.1


@pytest.mark.parametrize("bad", [{"base_channels": 12}, {"dilations": (0,)}, {"dilations": ()},
                                 {"inference_dtype": "float16"}, {"resolution": 30}])
def test_config_validation(probe, bad):
    with pytest.raises(ValueError):
        probe.ProbeConfig(**bad)


def test_trains_loads_and_compares(probe, tiny_store, tmp_path):
    from genexplore.predictors.registry import load_predictor
    from genexplore.predictors.train import TrainConfig, train
    from genexplore.world.grid import FREE, UNKNOWN

    cfg = TrainConfig(steps=3, batch_size=4, checkpoint_every=2, warmup_steps=0, seed=0,
                      threads=1, progress=False, device="cpu")
    result = train(probe.NAME, tiny_store, tmp_path / "run", cfg, model_config=tiny_config(probe))
    loaded = load_predictor(result.final)
    assert loaded.name == "probe" and loaded.config == tiny_config(probe)
    obs = np.full((40, 40), UNKNOWN, np.uint8)
    obs[:10] = FREE
    pred = loaded.predict(obs)
    assert pred.shape == (1, 40, 40) and np.all(pred[0, :10] == 0.0)
    table = probe.compare(str(tiny_store), ["prior", str(result.final)], max_per_level=2,
                          n_boot=50)
    rows = [line for line in table.splitlines() if line.startswith("| ") and "%" in line]
    assert len(rows) == 5
    assert all(line.split("|")[2].strip().startswith("0.000") for line in rows)  # prior: IoU 0


def test_paired_bootstrap_pools_maps_and_pairs_draws(probe):
    rng = np.random.default_rng(0)
    a = rng.integers(0, 50, size=(6, 3)).astype(float)  # 6 maps: tp, fp, fn
    b = a.copy()
    b[:, 0] += 5  # model 1 has 5 more true positives on every map
    out = probe.paired_map_bootstrap(np.stack([a, a, b]), 300, rng)
    tp, fp, fn = a.sum(axis=0)
    assert out["point"][0] == pytest.approx(tp / (tp + fp + fn))
    # an identical model differs by exactly 0 in every resample: pairing, not two samples
    assert out["diff"][0] == 0 and out["diff_lo"][0] == 0 and out["diff_hi"][0] == 0
    # a uniformly better model is better in every resample
    assert out["diff_lo"][1] > 0 and out["lo"][0] <= out["point"][0] <= out["hi"][0]
    # maps with no occupied cell at all give NaN, not 0
    assert np.isnan(probe.pooled_iou(np.zeros((1, 4, 3))))[0]
    with pytest.raises(ValueError, match="n_boot"):
        probe.paired_map_bootstrap(np.stack([a]), 0, rng)


def test_script_errors_are_one_line(probe, tmp_path, capsys):
    assert probe.main(["compare", "--data", str(tmp_path / "missing.zarr"), "--models", "lama"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and len(err.splitlines()) == 1


def test_compare_refuses_empty_input(probe, tiny_store):
    with pytest.raises(ValueError, match="at least one model"):
        probe.compare(str(tiny_store), [])
    with pytest.raises(ValueError, match="max_per_level"):
        probe.compare(str(tiny_store), ["prior"], max_per_level=0)
