"""The LaMa-style FFC network: shapes, Fourier branch, training reduces the loss, seeded
initialisation, traced inference (the predictor interface is the conformance check's, in
test_checker.py)."""

import numpy as np
import pytest
import torch

from genexplore.predictors.lama import LamaConfig, LamaPredictor, build_network, sobel_gradient_loss
from tests.helpers.predictors import TINY_LAMA


def _batch(n=4, s=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    target = (torch.rand(n, 1, s, s, generator=g) > 0.7).float()
    mask = (torch.rand(n, 1, s, s, generator=g) > 0.5).float()
    image = torch.where(mask > 0, torch.full_like(target, 0.5), 1.0 - target)
    return {"image": image, "mask": mask, "target": target}


def test_network_shapes_and_branches():
    # seeded: with an unlucky initialisation a ReLU inside the spectral branch can zero every
    # channel at some position, and the receptive-field check below would fail for that reason
    torch.manual_seed(0)
    cfg = LamaConfig(**TINY_LAMA)
    net = build_network(cfg)
    out = net(torch.rand(2, 1, 32, 32), torch.ones(2, 1, 32, 32))
    assert out.shape == (2, 1, 32, 32)
    assert net.n_local + net.n_global == cfg.base_channels * 2**cfg.n_downsample
    # the global branch really goes through the FFT: a single pixel change far away moves
    # every bottleneck position of the global features
    block = net.blocks[0]
    xg = torch.zeros(1, net.n_global, 8, 8)
    xg2 = xg.clone()
    xg2[0, :, 0, 0] = 5.0
    with torch.no_grad():
        d = (block.ffc1.g2g(xg2) - block.ffc1.g2g(xg)).abs().sum(dim=1)[0]
    assert (d[4:, 4:] > 0).all(), "spectral branch must have an image-wide receptive field"


def test_bf16_autocast_forward_runs():
    net = build_network(LamaConfig(**TINY_LAMA))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = net(torch.rand(1, 1, 32, 32), torch.ones(1, 1, 32, 32))
    assert torch.isfinite(out.float()).all()


def test_training_steps_reduce_loss_on_a_fixed_batch(tiny_lama):
    batch = _batch()
    opt = torch.optim.Adam(tiny_lama.parameters(), lr=3e-3)
    tiny_lama.model.train()
    losses = []
    for _ in range(30):
        loss, logs = tiny_lama.training_loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert set(logs) == {"bce", "gradient"}
    assert losses[-1] < 0.8 * losses[0]


def test_loss_weights_unknown_pixels_more(tiny_lama):
    batch = _batch()
    cfg0 = LamaPredictor(LamaConfig(**TINY_LAMA, known_weight=0.0, gradient_weight=0.0), seed=0)
    # with known_weight 0, changing the target on known pixels changes nothing
    b2 = dict(batch, target=torch.where(batch["mask"] > 0, batch["target"], 1 - batch["target"]))
    assert torch.allclose(cfg0.training_loss(batch)[0], cfg0.training_loss(b2)[0])
    assert not torch.allclose(tiny_lama.training_loss(batch)[0], tiny_lama.training_loss(b2)[0])


def test_sobel_loss_zero_for_equal_maps_and_positive_for_shift():
    t = torch.zeros(1, 1, 16, 16)
    t[..., 4:10, 4:10] = 1.0
    w = torch.ones_like(t)
    assert float(sobel_gradient_loss(t, t, w)) == 0.0
    assert float(sobel_gradient_loss(torch.roll(t, 3, dims=-1), t, w)) > 0.05


def test_seeded_init_is_reproducible_and_leaves_global_rng():
    state = torch.get_rng_state()
    a = LamaPredictor(LamaConfig(**TINY_LAMA), seed=3)
    b = LamaPredictor(LamaConfig(**TINY_LAMA), seed=3)
    assert torch.equal(torch.get_rng_state(), state)
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(va, vb), k


@pytest.mark.parametrize("bad", [dict(ratio_global=1.0), dict(n_downsample=0),
                                 dict(resolution=36, n_downsample=3), dict(inference_dtype="fp16"),
                                 dict(base_channels=0)])
def test_config_validation(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        LamaConfig(**{**TINY_LAMA, **bad})


def _maps(n, s=32, seed=0):
    rng = np.random.default_rng(seed)
    return rng.choice(np.array([0, 1, 2], dtype=np.uint8), size=(n, s, s), p=[0.4, 0.1, 0.5])


def test_traced_inference_is_bit_identical_to_eager():
    """The torch backend predicts through a TorchScript trace (no Python per layer); it must
    give exactly the eager module's probabilities, for another batch size than the one traced,
    after in-place weight updates (the trace shares the parameters) and after new weights."""
    torch.manual_seed(1)
    traced = LamaPredictor(LamaConfig(**TINY_LAMA, temperature=0.9))
    eager = LamaPredictor(traced.config)
    eager.load_state_dict(traced.state_dict())
    eager.trace_inference = False
    maps = _maps(3)
    for batch in (maps[:1], maps):
        np.testing.assert_array_equal(traced.predict_many(batch, n_samples=1, generator=0),
                                      eager.predict_many(batch, n_samples=1, generator=0))
    traces = [k for k in traced._exported if k[0] == "trace"]
    assert len(traces) == 1  # traced at batch 1, replayed at batch 3
    traced.predict_many(maps, n_samples=1, generator=0)
    assert [k for k in traced._exported if k[0] == "trace"] == traces
    with torch.no_grad():
        for a, b in zip(traced.model.parameters(), eager.model.parameters()):
            a.mul_(1.5)
            b.mul_(1.5)
    np.testing.assert_array_equal(traced.predict_many(maps, n_samples=1, generator=0),
                                  eager.predict_many(maps, n_samples=1, generator=0))
    torch.manual_seed(2)
    other = LamaPredictor(traced.config).state_dict()
    traced.load_state_dict(other)
    eager.load_state_dict(other)
    assert not any(k[0] == "trace" for k in traced._exported)  # new weights: traced afresh
    np.testing.assert_array_equal(traced.predict_many(maps, n_samples=1, generator=0),
                                  eager.predict_many(maps, n_samples=1, generator=0))


def test_training_mode_module_runs_eagerly(tiny_lama):
    x, m = torch.rand(1, 1, 32, 32), torch.ones(1, 1, 32, 32)
    tiny_lama.model.train()
    with torch.no_grad():
        tiny_lama.run_traced("network", tiny_lama.model, x, m)
    assert not tiny_lama._exported  # nothing traced from a module in training mode
