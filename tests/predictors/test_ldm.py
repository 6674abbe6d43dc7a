"""Tests for the ``ldm`` family (tiny VAE and latent UNet, 16 x 16 images, 2 sampling steps):
what is particular to it; the predictor interface is the conformance check's (test_checker.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from genexplore.predictors.ldm import LatentDiffusionConfig, LatentDiffusionPredictor
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from tests.helpers.predictors import TINY_FAMILIES

TINY = TINY_FAMILIES["ldm"]


@pytest.fixture()
def tiny():
    return LatentDiffusionPredictor(LatentDiffusionConfig(**TINY), seed=0)


def observed_grid() -> OccupancyGrid:
    cells = np.full((16, 16), UNKNOWN, np.uint8)
    cells[:6] = FREE
    cells[1:3, 2:6] = OCCUPIED
    return OccupancyGrid(cells)


def fixed_batch(n=4, s=16):
    g = torch.Generator().manual_seed(0)
    target = (torch.rand(n, 1, s, s, generator=g) > 0.7).float()
    mask = torch.zeros(n, 1, s, s)
    mask[:, :, s // 2:] = 1.0
    image = torch.where(mask > 0, torch.full_like(target, 0.5), 1 - target)
    return {"target": target, "image": image, "mask": mask}


@pytest.mark.filterwarnings("error::genexplore.predictors.checker.PredictorCheckWarning")
def test_the_ddim_sampler_conforms_too():
    """The conformance check (test_checker.py) runs the default sampler; the other one here."""
    from genexplore.predictors import check_predictor

    check_predictor(LatentDiffusionPredictor(LatentDiffusionConfig(**TINY, sampler="ddim"), seed=0))


def test_latent_geometry_and_input_channels(tiny):
    assert tiny.config.latent_size == 8
    assert tiny.model["unet"].config.in_channels == 9  # latent 4 + mask 1 + masked latent 4
    assert LatentDiffusionConfig().latent_size == 16  # shipped: 64 x 64 -> 4 x 16 x 16


def _train_steps(pred, batch, n=8, lr=3e-3):
    def loss():
        return pred.training_loss(batch, generator=torch.Generator().manual_seed(3))

    with torch.no_grad():
        before = float(loss())
    opt = torch.optim.Adam(pred.trainable_parameters(), lr=lr)
    pred.model.train()
    for _ in range(n):
        opt.zero_grad()
        loss().backward()
        opt.step()
    with torch.no_grad():
        return before, float(loss())


def test_stages_train_only_their_part_and_reduce_their_loss(tiny):
    assert tiny.training_stages() == ("vae", "unet")
    assert tiny.training_stage == "vae"
    batch = fixed_batch()
    vae_ids = {id(p) for p in tiny.model["vae"].parameters()}
    assert {id(p) for p in tiny.trainable_parameters()} == vae_ids
    unet_before = {k: v.clone() for k, v in tiny.model["unet"].state_dict().items()}
    before, after = _train_steps(tiny, batch)
    assert np.isfinite(before) and after < before
    for k, v in tiny.model["unet"].state_dict().items():
        torch.testing.assert_close(v, unet_before[k])

    tiny.set_training_stage("unet")
    assert {id(p) for p in tiny.trainable_parameters()} == {
        id(p) for p in tiny.model["unet"].parameters()}
    assert tiny.scale == 1.0 and int(tiny.model.latent_scale_micro) == 0
    vae_before = {k: v.clone() for k, v in tiny.model["vae"].state_dict().items()}
    before, after = _train_steps(tiny, batch)
    assert np.isfinite(before) and after < before
    assert tiny.scale != 1.0  # measured on the first stage-"unet" batch and kept
    for k, v in tiny.model["vae"].state_dict().items():
        torch.testing.assert_close(v, vae_before[k])

    # training the VAE again (e.g. a run initialised from a finished checkpoint) invalidates
    # the measured scale, so the next stage-"unet" batch measures it for the new VAE
    tiny.set_training_stage("vae")
    tiny.training_loss(batch, generator=0)
    assert tiny.scale == 1.0


def test_v_prediction_objective_trains():
    pred = LatentDiffusionPredictor(LatentDiffusionConfig(**TINY, prediction_type="v_prediction"),
                                    seed=0)
    pred.set_training_stage("unet")
    before, after = _train_steps(pred, fixed_batch())
    assert after < before
    assert pred.predict(observed_grid(), n_samples=2, generator=0).shape == (2, 16, 16)


def test_save_load_round_trip_keeps_weights_and_latent_scale(tiny, tmp_path):
    from genexplore.predictors.base import MapPredictor

    tiny.set_training_stage("unet")
    tiny.training_loss(fixed_batch(), generator=torch.Generator().manual_seed(0))
    folder = tiny.save_pretrained(tmp_path / "ckpt")
    loaded = MapPredictor.from_pretrained(folder)
    assert isinstance(loaded, LatentDiffusionPredictor) and loaded.config == tiny.config
    assert loaded.scale == tiny.scale != 1.0
    grid = observed_grid()
    np.testing.assert_array_equal(loaded.predict(grid, n_samples=2, generator=1),
                                  tiny.predict(grid, n_samples=2, generator=1))


def test_two_stage_training_through_the_generic_trainer(tiny_store, tmp_path):
    """Stage vae, then stage unet initialised from the vae run's final checkpoint."""
    from genexplore.predictors.base import MapPredictor
    from genexplore.predictors.train import TrainConfig, train

    common = dict(steps=2, batch_size=4, warmup_steps=0, checkpoint_every=2, log_every=1,
                  threads=1, progress=False, device="cpu")
    cfg = {**TINY, "resolution": 32, "max_scale": 2.0}
    vae_run = train("ldm", tiny_store, tmp_path / "vae", TrainConfig(stage="vae", **common),
                    model_config=cfg)
    unet_run = train("ldm", tiny_store, tmp_path / "unet", TrainConfig(stage="unet", **common),
                     model_config=cfg, init_from=vae_run.final)
    first = MapPredictor.from_pretrained(vae_run.final)
    second = MapPredictor.from_pretrained(unet_run.final)
    for k, v in first.model["vae"].state_dict().items():  # the VAE stayed frozen in stage 2
        torch.testing.assert_close(second.model["vae"].state_dict()[k], v)
    assert first.scale == 1.0 and second.scale != 1.0
    assert second.predict(np.zeros((40, 40), np.uint8), n_samples=2, generator=0).shape == (2, 40, 40)


@pytest.mark.parametrize("field,value,match", [
    ("vae_block_out_channels", (8, 16, 16, 16, 16), "divide the side"),
    ("unet_norm_num_groups", 5, "must divide"),
    ("prediction_type", "sample", "allowed"),
    ("sampler", "euler", "allowed"),
    ("num_inference_steps", 0, "num_inference_steps"),
])
def test_bad_config_is_refused_naming_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        LatentDiffusionConfig(**{**TINY, field: value})


def test_traced_sampling_is_bit_identical_to_eager(tiny):
    """The torch backend runs the UNet and the decoder through TorchScript traces: the samples
    must be exactly the eager modules' (same noise, same scheduler steps)."""
    eager = LatentDiffusionPredictor(tiny.config, seed=0)
    eager.trace_inference = False
    grid = observed_grid()
    for k in (2, 3):  # traced at batch 2, replayed at batch 3
        np.testing.assert_array_equal(tiny.predict(grid, n_samples=k, generator=5),
                                      eager.predict(grid, n_samples=k, generator=5))
    assert sorted(key[1] for key in tiny._exported if key[0] == "trace") == ["decoder", "unet"]
    assert not eager._exported
