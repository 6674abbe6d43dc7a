"""The data set store: schema, single writer, resume checks and the SnapshotStore reader."""

from __future__ import annotations

import json

import numpy as np
import pytest
import zarr

from genexplore.datagen.dataset import (
    DATASET_FORMAT,
    MapBlock,
    SnapshotStore,
    SplitLayout,
    StoreWriter,
)

H, W = 12, 10
LEVELS = (0.2, 0.5, 0.8)


def _layout(name="train", n_maps=4, n_rollouts=2):
    return SplitLayout(name=name, n_maps=n_maps, n_rollouts=n_rollouts, levels=LEVELS,
                       shape=(H, W), resolution_m=0.5, split_key=7,
                       map_seeds=np.arange(100, 100 + n_maps, dtype=np.uint64))


def _block(m, n_rollouts=2, seed=0):
    rng = np.random.default_rng([seed, m])
    truth = rng.integers(1, 3, (H, W)).astype(np.uint8)
    snaps = rng.integers(0, 3, (n_rollouts, len(LEVELS), H, W)).astype(np.uint8)
    valid = np.ones((n_rollouts, len(LEVELS)), dtype=bool)
    valid[-1, -1] = False  # the last rollout never reached the last level
    snaps[~valid] = 0
    cov = np.where(valid, np.array(LEVELS) + 0.01, np.nan).astype(np.float32)
    return MapBlock(map_index=m, truth=truth, labels=(truth == 2).astype(np.int32) * (m + 1),
                    snapshots=snaps, coverage=cov, time_s=np.where(valid, 1.0, np.nan),
                    valid=valid)


ATTRS = {"town_version": "town-test", "config": {"seed": 3, "n": [1, 2]}, "seed": 3,
         "created_by": "test"}


@pytest.fixture
def store(tmp_path):
    path = tmp_path / "ds.zarr"
    with StoreWriter.open_or_create(path, [_layout(), _layout("test", 2, 1)], ATTRS) as writer:
        for m in (0, 2, 3):
            writer.write_map("train", _block(m))
        writer.write_map("test", _block(1, n_rollouts=1))
    return path


def test_round_trip_and_schema(store):
    ds = SnapshotStore.open(store)
    assert ds.splits == ["test", "train"]
    assert ds.attrs["format"] == DATASET_FORMAT and ds.town_version == "town-test"
    assert ds.config == ATTRS["config"]
    np.testing.assert_allclose(ds.levels("train"), LEVELS)
    assert ds.n_maps("train") == 4 and ds.n_rollouts("train") == 2 and ds.shape("train") == (H, W)
    assert ds.done("train").tolist() == [True, False, True, True]
    assert ds.map_seeds("train").tolist() == [100, 101, 102, 103]
    g = zarr.open_group(str(store), mode="r")["train"]
    assert g["snapshots"].shape == (4, 2, 3, H, W) and g["snapshots"].dtype == np.uint8
    assert g["snapshots"].chunks == (1, 1, 1, H, W)
    assert g["labels"].dtype == np.int32 and g["truth"].shape == (4, H, W)
    b = _block(2)
    np.testing.assert_array_equal(ds.truth("train", 2), b.truth)
    np.testing.assert_array_equal(ds.labels("train", 2), b.labels)
    cov = ds.coverage("train")
    assert np.isnan(cov[2, 1, 2]) and cov[2, 0, 0] == pytest.approx(0.21)
    assert np.isnan(cov[1]).all()  # never written


def test_index_filters_valid_done_and_levels(store):
    ds = SnapshotStore.open(store)
    idx = ds.index("train")
    assert idx.dtype == np.int64 and idx.shape == (3 * 5, 3)  # 3 done maps x 5 valid each
    assert set(idx[:, 0]) == {0, 2, 3}
    assert not any((row[1], row[2]) == (1, 2) for row in idx.tolist())
    assert len(ds.index("train", only_done=False)) == 15  # map 1 has no valid snapshots
    mid = ds.index("train", levels=[0.5])
    assert set(mid[:, 2]) == {1} and len(mid) == 6
    with pytest.raises(ValueError, match="level 0.3 is not stored"):
        ds.index("train", levels=[0.3])
    with pytest.raises(KeyError, match="split 'val'"):
        ds.index("val")


def test_read_keeps_the_order_of_idx(store):
    ds = SnapshotStore.open(store)
    # maps 0 and 3: a third of their snapshots (whole-shard reads); map 2: one chunk read
    idx = np.array([[3, 1, 0], [0, 0, 2], [2, 1, 1], [3, 0, 1], [0, 0, 2]])
    snaps, truth = ds.read("train", idx)
    assert snaps.shape == (5, H, W) and snaps.dtype == np.uint8 and truth.dtype == np.uint8
    for k, (m, r, lv) in enumerate(idx):
        b = _block(int(m))
        np.testing.assert_array_equal(snaps[k], b.snapshots[r, lv])
        np.testing.assert_array_equal(truth[k], b.truth)
    assert ds.read("train", np.zeros((0, 3), np.int64))[0].shape == (0, H, W)
    with pytest.raises(ValueError, match="rollout 5 out of range"):
        ds.read("train", np.array([[0, 5, 0]]))
    with pytest.raises(ValueError, match=r"\[B, 3\]"):
        ds.read("train", np.array([0, 0, 0]))


def test_open_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        SnapshotStore.open(tmp_path / "missing.zarr")
    (tmp_path / "plain").mkdir()
    with pytest.raises(ValueError, match="not a genexplore dataset store"):
        SnapshotStore.open(tmp_path / "plain")
    zarr.open_group(str(tmp_path / "other.zarr"), mode="w", attributes={"format": "x"})
    with pytest.raises(ValueError, match="has format 'x'"):
        SnapshotStore.open(tmp_path / "other.zarr")


def test_reopen_accepts_same_config_and_refuses_another(store):
    with StoreWriter.open_or_create(store, [_layout()], ATTRS) as writer:
        assert writer.done("train").tolist() == [True, False, True, True]
    other = json.loads(json.dumps(ATTRS))
    other["config"]["seed"] = 4
    with pytest.raises(ValueError, match=r"different config \(config.seed: stored"):
        StoreWriter.open_or_create(store, [_layout()], other)
    with pytest.raises(ValueError, match=r"different config \(town_version: stored .town-test., asked .town-v9.\)"):
        StoreWriter.open_or_create(store, [_layout()], {**ATTRS, "town_version": "town-v9"})


def test_rewrite_is_idempotent_and_partial_files_are_cleaned(store):
    part = store / "train" / "truth" / "c" / "1" / "0" / "0.deadbeef.partial"
    part.parent.mkdir(parents=True, exist_ok=True)
    part.write_bytes(b"half a chunk")
    with StoreWriter.open_or_create(store, [_layout()], ATTRS) as writer:
        assert not part.exists()
        writer.write_map("train", _block(2))  # a restart rewrites an un-flagged map: same data
    ds = SnapshotStore.open(store)
    np.testing.assert_array_equal(ds.read("train", np.array([[2, 1, 1]]))[0][0],
                                  _block(2).snapshots[1, 1])
    assert not list(store.parent.glob(".ds.zarr.creating-*"))


def test_write_rejects_wrong_shapes(store):
    with StoreWriter.open_or_create(store, [_layout()], ATTRS) as writer:
        with pytest.raises(ValueError, match="snapshots shape"):
            writer.write_map("train", _block(1, n_rollouts=3))
        assert not writer.done("train")[1]


def test_summary_counts(store):
    s = SnapshotStore.open(store).summary()
    train = s["splits"]["train"]
    assert train["done_maps"] == 3 and train["n_maps"] == 4 and train["snapshots"] == 15
    assert [lv["snapshots"] for lv in train["levels"]] == [6, 6, 3]
    assert train["levels"][2]["missing"] == 3
    assert train["levels"][0]["mean_coverage"] == pytest.approx(0.21)
    assert s["splits"]["test"]["snapshots"] == 2 and s["size_bytes"] > 0


def _files(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_the_writers_shard_encoding_gives_zarrs_bytes(tmp_path, monkeypatch):
    """The writer encodes a map's snapshot shard itself; the files equal zarr's own."""
    from genexplore.datagen import dataset

    blocks = [_block(m, seed=4) for m in range(4)]
    fast, slow = tmp_path / "fast.zarr", tmp_path / "slow.zarr"
    with StoreWriter.open_or_create(fast, [_layout()], ATTRS) as writer:
        assert dataset._ShardEncoder.for_array(writer._split("train")["snapshots"]) is not None
        for b in blocks:
            writer.write_map("train", b)
    monkeypatch.setattr(dataset._ShardEncoder, "for_array", classmethod(lambda cls, arr: None))
    with StoreWriter.open_or_create(slow, [_layout()], ATTRS) as writer:
        for b in blocks:
            writer.write_map("train", b)
    a, b = _files(fast), _files(slow)
    assert a.keys() == b.keys() and any("snapshots/c/3" in str(k) for k in a)
    assert all(a[k] == b[k] for k in a)
    ds = SnapshotStore.open(fast)
    assert ds.verify() == []
    np.testing.assert_array_equal(ds.map_snapshots("train", 2), blocks[2].snapshots)


def test_small_rows_are_buffered_and_written_done_last(tmp_path):
    path = tmp_path / "ds.zarr"
    with pytest.raises(ValueError, match="flush_maps"):
        StoreWriter.open_or_create(path, [_layout(n_maps=5)], ATTRS, flush_maps=0)
    writer = StoreWriter.open_or_create(path, [_layout(n_maps=5)], ATTRS, flush_maps=3)
    for m in (0, 1):
        writer.write_map("train", _block(m))
    # not flushed yet: a reader sees no map done (a crash now redoes maps 0 and 1)
    assert not SnapshotStore.open(path).done("train").any()
    writer.write_map("train", _block(2))  # the third map flushes the buffer
    assert SnapshotStore.open(path).done("train").tolist() == [True, True, True, False, False]
    writer.write_map("train", _block(4))
    assert writer.done("train").tolist() == [True, True, True, False, True]  # done() flushes
    writer.write_map("train", _block(3))
    writer.close()  # close flushes too
    ds = SnapshotStore.open(path)
    assert ds.done("train").all() and ds.verify() == []
    np.testing.assert_array_equal(ds.coverage("train")[3], _block(3).coverage)


def test_an_unclosed_default_writer_leaves_its_maps_done(tmp_path):
    path = tmp_path / "ds.zarr"
    writer = StoreWriter.open_or_create(path, [_layout()], ATTRS)
    writer.write_map("train", _block(1))
    assert SnapshotStore.open(path).done("train").tolist() == [False, True, False, False]
    writer.close()
