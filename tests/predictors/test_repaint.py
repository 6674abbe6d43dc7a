"""Tests for the ``repaint`` family (tiny UNet, 16 x 16, a handful of RePaint steps, CPU): what
is particular to it; the predictor interface is the conformance check's (test_checker.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from genexplore.predictors.repaint import RePaintConfig, RePaintPredictor, repaint_keep_mask
from tests.helpers.predictors import TINY_FAMILIES

TINY = TINY_FAMILIES["repaint"]


@pytest.fixture()
def tiny():
    return RePaintPredictor(RePaintConfig(**TINY), seed=0)


def fixed_batch(n=4, s=16):
    g = torch.Generator().manual_seed(0)
    target = (torch.rand(n, 1, s, s, generator=g) > 0.7).float()
    return {"target": target, "image": 1 - target, "mask": torch.zeros(n, 1, s, s)}


def test_mask_convention_known_region_is_kept(tiny):
    """RePaint's scheduler keeps mask == 1; ours marks unknown with 1.  The known pixels of the
    model-resolution output must equal the observation exactly (the last RePaint step sets
    them to the original image), the unknown ones come from the model."""
    s = 16
    rng = np.random.default_rng(0)
    images = np.full((1, s, s), 0.5, np.float32)
    masks = np.ones((1, s, s), np.float32)
    images[0, :8] = rng.choice([0.0, 1.0], size=(8, s))  # known half: occupied/free pixels
    masks[0, :8] = 0.0
    prob = tiny._inpaint(images, masks, 2, torch.Generator().manual_seed(0))
    assert prob.shape == (1, 2, s, s)
    np.testing.assert_allclose(prob[0, :, :8], np.broadcast_to(1 - images[0, :8], (2, 8, s)),
                               atol=1e-5)
    assert not np.allclose(prob[0, 0, 8:], 0.5, atol=1e-3)
    np.testing.assert_array_equal(repaint_keep_mask(torch.tensor([1.0, 0.0])),
                                  torch.tensor([0.0, 1.0]))


def test_keep_mask_keeps_masked_pixels_that_hold_an_observed_wall():
    unknown = torch.tensor([1.0, 1.0, 1.0, 0.0])
    image = torch.tensor([0.0, 0.5, 1.0, 1.0])  # wall behind the mask rule, unseen, free, known
    np.testing.assert_array_equal(repaint_keep_mask(unknown, image),
                                  torch.tensor([1.0, 0.0, 0.0, 1.0]))


def test_observed_walls_survive_inpainting_only_with_the_rule(tiny):
    s = tiny.resolution
    images = np.full((1, s, s), 0.5, np.float32)
    masks = np.ones((1, s, s), np.float32)
    images[0, 4, :] = 0.2  # a wall pixel row whose footprint is mostly unknown (masked)
    out = {}
    for keep in (True, False):
        tiny.config = dataclasses.replace(tiny.config, keep_observed_walls=keep)
        out[keep] = tiny._inpaint(images, masks, 1, torch.Generator().manual_seed(0))[0, 0, 4]
    np.testing.assert_allclose(out[True], 0.8, atol=1e-5)  # brightness 0.2 = occupancy 0.8
    assert np.abs(out[False] - 0.8).max() > 0.05
    with pytest.raises(ValueError, match="keep_observed_walls"):
        RePaintConfig(keep_observed_walls="yes")


def test_training_loss_is_finite_and_decreases(tiny):
    batch = fixed_batch()

    def loss():
        return tiny.training_loss(batch, generator=torch.Generator().manual_seed(3))

    with torch.no_grad():
        before = float(loss())
    assert np.isfinite(before)
    opt = torch.optim.Adam(tiny.trainable_parameters(), lr=3e-3)
    tiny.model.train()
    for _ in range(8):
        opt.zero_grad()
        loss().backward()
        opt.step()
    with torch.no_grad():
        assert float(loss()) < before


def test_training_batch_of_wrong_resolution_is_refused(tiny):
    with pytest.raises(ValueError, match=r"expected \[B, 1, 16, 16\]"):
        tiny.training_loss(fixed_batch(s=32))


def test_default_config_is_the_papers_sampling():
    cfg = RePaintConfig()
    assert (cfg.num_inference_steps, cfg.jump_length, cfg.jump_n_sample) == (100, 10, 10)
    assert cfg.resolution * cfg.max_scale >= 200  # a 200 x 200 paper map fits
    small = RePaintPredictor(RePaintConfig(**{**TINY, "num_inference_steps": 100,
                                              "jump_length": 10, "jump_n_sample": 10}))
    assert small.n_unet_evaluations() == 910  # 100 steps, jumps of 10 resampled 10 times


@pytest.mark.parametrize("field,value,match", [
    ("block_out_channels", (8,), "at least two"),
    ("norm_num_groups", 3, "must divide"),
    ("beta_schedule", "cosine", "allowed"),
    ("jump_length", 0, "jump_length"),
    ("resolution", 20, "multiple of 8"),
])
def test_bad_config_is_refused_naming_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        RePaintConfig(**{**TINY, field: value})
