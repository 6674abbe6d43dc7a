"""Training batches: keys and shapes, chunked reading, determinism, resuming, augmentation."""

import numpy as np
import pytest
import torch

from genexplore.datagen.store import SnapshotStore
from genexplore.predictors.data import BATCH_KEYS, DataConfig, SnapshotBatches, dihedral, large_mask
from genexplore.predictors.encoding import encode, truth_to_image


def _batches(store, n, **kw):
    it = SnapshotBatches(store, resolution=32, batch_size=4, seed=kw.pop("seed", 1),
                         config=DataConfig(**kw))
    return it, [it.next_batch() for _ in range(n)]


def test_batch_keys_shapes_and_values(tiny_store):
    _, (b,) = _batches(tiny_store, 1, dihedral=False)
    assert set(b) == set(BATCH_KEYS)
    for k in ("image", "mask", "target", "truth_image"):
        assert b[k].shape == (4, 1, 32, 32) and b[k].dtype == torch.float32
    assert b["index"].shape == (4, 3) and b["level"].shape == (4,)
    assert set(np.unique(b["mask"].numpy())) <= {0.0, 1.0}
    torch.testing.assert_close(b["truth_image"], 1 - b["target"])
    # without augmentation the batch is exactly the encoding of the stored snapshot
    store = SnapshotStore.open(tiny_store)
    snaps, truths = store.read("train", b["index"].numpy())
    for i in range(4):
        enc = encode(snaps[i], 32)
        np.testing.assert_array_equal(b["image"][i, 0].numpy(), enc.image)
        np.testing.assert_array_equal(b["mask"][i, 0].numpy(), enc.mask)
        np.testing.assert_array_equal(b["target"][i, 0].numpy(), truth_to_image(truths[i], 32))
    levels = store.levels("train")
    np.testing.assert_allclose(b["level"].numpy(), levels[b["index"][:, 2].numpy()])


def test_same_seed_same_batches_other_seed_other_order(tiny_store):
    _, a = _batches(tiny_store, 5)
    _, b = _batches(tiny_store, 5)
    _, c = _batches(tiny_store, 5, seed=2)
    for x, y in zip(a, b):
        for k in BATCH_KEYS:
            assert torch.equal(x[k], y[k])
    assert not all(torch.equal(x["index"], y["index"]) for x, y in zip(a, c))


def test_resume_from_state_gives_the_same_batches(tiny_store):
    it, straight = _batches(tiny_store, 12)  # 36 rows / 4 = 9 per epoch: crosses an epoch
    first, _ = _batches(tiny_store, 7)
    state = first.state_dict()
    resumed = SnapshotBatches(tiny_store, resolution=32, batch_size=4, seed=1)
    resumed.load_state_dict(state)
    for want in straight[7:]:
        got = resumed.next_batch()
        for k in BATCH_KEYS:
            assert torch.equal(got[k], want[k])
    assert it.epoch == 1


def test_read_by_map_equals_store_read(tiny_store):
    from genexplore.predictors.data import read_by_map

    store = SnapshotStore.open(tiny_store)
    rows = store.index("train")[::3]
    for a, b in zip(read_by_map(store, "train", rows), store.read("train", rows)):
        np.testing.assert_array_equal(a, b)


def test_epoch_visits_every_snapshot_once_reading_in_chunks(tiny_store, monkeypatch):
    import genexplore.predictors.data as data_mod

    store = SnapshotStore.open(tiny_store)
    reads = []
    real = data_mod.read_by_map

    def spy(store_, split, idx):
        reads.append(np.asarray(idx).copy())
        return real(store_, split, idx)

    monkeypatch.setattr(data_mod, "read_by_map", spy)
    it = SnapshotBatches(store, resolution=32, batch_size=4, seed=0,
                         config=DataConfig(maps_per_chunk=2))
    seen = np.concatenate([it.next_batch()["index"].numpy() for _ in range(it.batches_per_epoch)])
    assert len(np.unique(seen, axis=0)) == len(seen) == 36
    # each chunk (2 maps x 2 rollouts x 3 levels = 12 rows) is read once, as one call
    assert len(reads) == 3 and all(len(r) == 12 for r in reads)
    assert all(len(np.unique(r[:, 0])) == 2 for r in reads)
    assert len(it._cache) <= 2


def test_levels_filter_and_errors(tiny_store):
    _, (b,) = _batches(tiny_store, 1, levels=(0.5,))
    assert np.allclose(b["level"].numpy(), 0.5)
    with pytest.raises(ValueError, match="split 'nope'"):
        _batches(tiny_store, 1, split="nope")
    with pytest.raises(ValueError, match="fewer than one batch"):
        SnapshotBatches(tiny_store, resolution=32, batch_size=100, seed=0)
    with pytest.raises(FileNotFoundError):
        SnapshotBatches("/nonexistent/store.zarr", resolution=32, batch_size=4, seed=0)
    with pytest.raises(ValueError, match="large_mask_prob"):
        DataConfig(large_mask_prob=1.5)


def test_large_masks_replace_the_observation(tiny_store):
    it = SnapshotBatches(tiny_store, resolution=40, batch_size=4, seed=1,  # 40 = map side
                         config=DataConfig(large_mask_prob=1.0, dihedral=False))
    b = it.next_batch()
    assert np.isnan(b["level"].numpy()).all()
    known = b["mask"] == 0
    assert 0 < known.float().mean() < 1
    # outside the synthetic mask the observation is the truth itself
    torch.testing.assert_close(b["image"][known], b["truth_image"][known], atol=1e-5, rtol=0)


def test_large_mask_geometry():
    rng = np.random.default_rng(0)
    fractions = [large_mask((200, 200), rng).mean() for _ in range(30)]
    assert 0.1 < np.mean(fractions) < 0.8 and max(fractions) < 1.0


def test_dihedral_group():
    a = np.arange(12).reshape(3, 4)
    outs = {dihedral(a, k).tobytes() + bytes(dihedral(a, k).shape) for k in range(8)}
    assert len(outs) == 8
    np.testing.assert_array_equal(dihedral(a, 0), a)


def test_the_reader_configs_use_the_shared_validators(tiny_store):
    assert DataConfig(maps_per_chunk=np.int64(2)).maps_per_chunk == 2  # numpy ints pass
    with pytest.raises(ValueError, match=r"maps_per_chunk must be an integer in \[1, inf\]"):
        DataConfig(maps_per_chunk=True)  # bools do not
    with pytest.raises(ValueError, match="level must be a number"):
        DataConfig(levels=("a",))
    with pytest.raises(ValueError, match=r"batch_size must be an integer in \[1, inf\]"):
        SnapshotBatches(tiny_store, resolution=16, batch_size=0, seed=0)
