"""The store's format: arrays, dtypes and chunks as documented, checksums, refused formats."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import zarr

from genexplore.core.errors import DataError
from genexplore.datagen.store import DATASET_FORMAT, SnapshotStore, SplitLayout, checksum
from tests.helpers.store import ATTRS, LEVELS, H, W, block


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
    b = block(2)
    np.testing.assert_array_equal(ds.truth("train", 2), b.truth)
    np.testing.assert_array_equal(ds.labels("train", 2), b.labels)
    cov = ds.coverage("train")
    assert np.isnan(cov[2, 1, 2]) and cov[2, 0, 0] == pytest.approx(0.21)
    assert np.isnan(cov[1]).all()  # never written


def test_checksum_is_the_little_endian_blake2b_of_the_c_order_bytes():
    a = np.arange(6, dtype=np.uint16).reshape(2, 3)
    want = int.from_bytes(hashlib.blake2b(a.tobytes(), digest_size=8).digest(), "little")
    assert checksum(a) == want == checksum(np.asfortranarray(a))  # the values, not the memory
    assert checksum(a[:1], a[1:]) == want  # several arrays: their bytes in a row


def test_a_split_layout_refuses_seeds_of_another_length():
    with pytest.raises(ValueError, match=r"split 'train': map_seeds has shape \(2,\), expected \(3,\)"):
        SplitLayout(name="train", n_maps=3, n_rollouts=1, levels=LEVELS, shape=(H, W),
                    resolution_m=0.5, split_key=0, map_seeds=np.arange(2))


def test_open_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        SnapshotStore.open(tmp_path / "missing.zarr")
    (tmp_path / "plain").mkdir()
    with pytest.raises(ValueError, match="not a genexplore dataset store"):
        SnapshotStore.open(tmp_path / "plain")
    zarr.open_group(str(tmp_path / "other.zarr"), mode="w", attributes={"format": "x"})
    with pytest.raises(ValueError, match="has format 'x'"):
        SnapshotStore.open(tmp_path / "other.zarr")


def test_an_old_format_store_is_refused_with_regenerate_advice(whole_store):
    root = zarr.open_group(str(whole_store), mode="r+")
    root.attrs["format"] = "genexplore-dataset-v1"
    with pytest.raises(DataError, match="old format 'genexplore-dataset-v1'.*regenerate"):
        SnapshotStore.open(whole_store)
