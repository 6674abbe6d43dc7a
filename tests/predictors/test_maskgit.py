"""The masked-decoding sampler: its schedule, its training reveals and its samples."""

from __future__ import annotations

import json

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.predictors.maskgit import (
    MaskedDecodingConfig,
    MaskedDecodingPredictor,
    masked_share_after,
    patch_ids,
    reveal_truth_patches,
)
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN
from tests.helpers.predictors import TINY_FAMILIES, TINY_LAMA

TINY = TINY_FAMILIES["maskgit"]


def _tiny(**over) -> MaskedDecodingPredictor:
    return MaskedDecodingPredictor(MaskedDecodingConfig(**{**TINY, **over}), seed=0)


@pytest.mark.parametrize("bad", [dict(patch_px=(0,)), dict(patch_px=(64,)), dict(patch_px="8"),
                                 dict(order="raster"), dict(train_patch_px=()),
                                 dict(reveal_prob=1.5), dict(reveal_max=-0.1),
                                 dict(confidence_noise=-1.0)])
def test_config_validation_names_the_field(bad):
    field = next(iter(bad))
    with pytest.raises(InputError, match=field):
        MaskedDecodingConfig(**{**TINY, **bad})


def test_config_round_trips_through_json_lists():
    from genexplore.core.config import from_dict, to_dict

    cfg = MaskedDecodingConfig(**TINY)
    back = from_dict(MaskedDecodingConfig, json.loads(json.dumps(to_dict(cfg))))
    assert back == cfg and back.patch_px == (8, 4)


def test_cosine_schedule_falls_from_one_and_leaves_some_for_the_last_prediction():
    shares = [masked_share_after(r, 3) for r in range(3)]
    assert shares == sorted(shares, reverse=True)
    assert shares[0] < 1.0 and shares[-1] > 0.0
    assert masked_share_after(0, 1) == pytest.approx(np.cos(np.pi / 4))


def test_patch_ids_tile_the_image_in_squares():
    ids, n = patch_ids(8, 4)
    assert ids.shape == (8, 8) and len(set(ids.flatten().tolist())) == 4
    assert ids[0, 0] == ids[3, 3] != ids[0, 4]
    shifted, _ = patch_ids(8, 4, 1, 1)
    assert shifted[0, 0] == shifted[2, 2] != shifted[3, 3]  # offset 1 moves the boundary
    assert int(ids.max()) < n


def test_reveal_truth_patches_reveals_only_masked_pixels_with_the_truth():
    import torch

    g = torch.Generator().manual_seed(0)
    b, s = 16, 32
    mask = torch.zeros(b, 1, s, s)
    mask[:, :, :, 16:] = 1.0
    image = torch.where(mask > 0, torch.full_like(mask, 0.5), torch.ones_like(mask))
    target = (torch.rand(b, 1, s, s, generator=g) > 0.7).float()
    new_image, new_mask = reveal_truth_patches(image, mask, target, g, reveal_prob=1.0,
                                               reveal_max=0.9, patch_sides=(4,))
    revealed = (mask > 0) & (new_mask == 0)
    assert revealed.any()
    assert torch.equal(new_image[~revealed], image[~revealed])  # the rest untouched
    assert torch.equal(new_image[revealed], 1.0 - target[revealed])  # truth, input polarity
    assert not ((mask == 0) & (new_mask != 0)).any()  # known pixels stay known
    # revealed in whole 4 x 4 patches (the grid offset is random): every revealed pixel has a
    # revealed neighbour
    r = revealed[:, 0].float()
    neigh = (torch.nn.functional.max_pool2d(r[:, None], 3, 1, 1)[:, 0] * 9
             - r).clamp_min(0)
    assert bool((neigh[r > 0] > 0).all())
    same_image, same_mask = reveal_truth_patches(image, mask, target, g, reveal_prob=0.0,
                                                 reveal_max=0.9, patch_sides=(4,))
    assert torch.equal(same_image, image) and torch.equal(same_mask, mask)


def _observed(rng, shape=(40, 40)):
    truth = np.full(shape, FREE, np.uint8)
    truth[5:12, 5:15] = OCCUPIED
    truth[25:35, 20:30] = OCCUPIED
    obs = truth.copy()
    obs[:, 18:] = UNKNOWN
    return obs, truth


def test_samples_have_shape_differ_between_chains_and_repeat_with_the_seed():
    obs, _ = _observed(np.random.default_rng(0))
    p = _tiny()
    a = p.predict(obs, n_samples=3, generator=np.random.default_rng(1))
    b = p.predict(obs, n_samples=3, generator=np.random.default_rng(1))
    c = p.predict(obs, n_samples=3, generator=np.random.default_rng(2))
    assert a.shape == (3, 40, 40) and a.dtype == np.float32
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert not np.array_equal(a[0], a[1])
    known = obs != UNKNOWN
    assert np.array_equal(a[:, known], np.broadcast_to(obs[known] == OCCUPIED, (3, known.sum())))


def test_revealed_pixels_are_hard_and_the_schedule_leaves_its_share_masked():
    import torch

    p = _tiny(patch_px=(4, 4))
    s = p.resolution
    images = np.full((2, s, s), 0.5, np.float32)
    masks = np.ones((2, s, s), np.float32)
    masks[:, :, : s // 4] = 0.0
    images[:, :, : s // 4] = 1.0
    seen = {}
    original = p._reveal_round

    def spy(image, mask, *args):
        image, mask = original(image, mask, *args)
        seen["mask"], seen["image"] = mask.clone(), image.clone()
        return image, mask

    p._reveal_round = spy
    out = p._inpaint(images, masks, 2, torch.Generator().manual_seed(0))
    assert out.shape == (2, 2, s, s)
    masked_left = float((seen["mask"] > 0.5).float().mean(dim=(1, 2, 3)).mean())
    goal = 0.75 * masked_share_after(1, 2)
    assert abs(masked_left - goal) < 4 * 4 / (s * s) * 4  # within a few patches of the goal
    revealed = (seen["mask"] < 0.5)[:, 0].numpy().reshape(2, 2, s, s) & (masks[:, None] > 0.5)
    assert revealed.any()
    assert set(np.unique(out[revealed])) <= {0.0, 1.0}


def test_confidence_order_reveals_the_most_certain_patches_first():
    import torch

    p = _tiny(order="confidence", confidence_noise=0.0, patch_px=(8,))
    s = p.resolution  # 32: 4 x 4 patches of 8 (offset drawn; the patch of a corner is certain)
    image = torch.full((1, 1, s, s), 0.5)
    mask = torch.ones(1, 1, s, s)
    prob = torch.full((1, 1, s, s), 0.5)
    prob[..., :4, :4] = 0.99  # one certain corner; the rest undecided
    masked0 = torch.tensor([float(s * s)])
    # one round of one: reveal down to cos(pi/4) ~ 71 % masked, i.e. a few patches; the certain
    # corner must be among them whatever the grid offset
    _, new_mask = p._reveal_round(image, mask, prob, masked0, 0, 1, 8, torch.Generator().manual_seed(3))
    assert bool((new_mask[..., :4, :4] == 0).all())
    rand = _tiny(order="random", patch_px=(8,))
    hits = 0
    for seed in range(20):
        _, m = rand._reveal_round(image, mask, prob, masked0, 0, 1, 8,
                                  torch.Generator().manual_seed(seed))
        hits += bool((m[..., :4, :4] == 0).all())
    assert hits < 20  # the random order does not always take it


def test_training_loss_reveals_and_trains(tiny_store, tmp_path):
    from genexplore.predictors.train import TrainConfig, train

    fast = dict(batch_size=2, checkpoint_every=1, log_every=1, threads=1, progress=False)
    lama = train("lama", tiny_store, tmp_path / "lama", TrainConfig(steps=1, **fast),
                 model_config=TINY_LAMA)
    res = train("maskgit", tiny_store, tmp_path / "mg", TrainConfig(steps=2, **fast),
                model_config=TINY, init_from=lama.final)
    card = json.loads((res.final / "config.json").read_text())
    assert card["predictor"] == "maskgit" and card["training"]["init_from"].endswith("final")
    with pytest.raises(InputError, match="not 'ldm'"):  # a family the network is not
        train("ldm", tiny_store, tmp_path / "x", TrainConfig(steps=1, **fast),
              model_config=TINY_FAMILIES["ldm"], init_from=lama.final)


def test_no_reveal_rounds_is_the_network_s_deterministic_prediction():
    from genexplore.predictors.lama import LamaConfig, LamaPredictor

    obs, _ = _observed(np.random.default_rng(0))
    p = _tiny(patch_px=())
    lama = LamaPredictor(LamaConfig(**TINY_LAMA))
    lama.load_state_dict(p.state_dict())
    got = p.predict(obs, n_samples=2, generator=np.random.default_rng(0))
    want = lama.predict(obs)[0]
    assert np.allclose(got[0], want, atol=1e-6) and np.array_equal(got[0], got[1])
