"""A single snapshot of a damaged shard read on its own: :meth:`SnapshotStore.read` fetches a
lone snapshot chunk by chunk (not the map's whole shard), and that path must refuse damage as
the whole-shard path does: raise, never return zeros or another map's pixels."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import zarr

from genexplore.core.errors import DataError
from genexplore.datagen.store import SnapshotStore, StoreDamagedError
from tests.helpers.store import LEVELS, block, delete, truncate, zero

SHARD = "train/snapshots/c/1/0/0/0/0"
"""The shard file of map 1's snapshots (2 rollouts x 3 levels)."""


def _one(m: int, r: int, lv: int) -> np.ndarray:
    return np.array([[m, r, lv]], dtype=np.int64)


def test_one_snapshot_is_read_chunk_by_chunk(whole_store, monkeypatch):
    """The premise: a lone row takes the per-chunk path (a 1/6 share of the map's snapshots)."""
    def whole_shard(self, *args):
        raise AssertionError("read the whole shard")

    ds = SnapshotStore.open(whole_store)
    monkeypatch.setattr(SnapshotStore, "map_snapshots", whole_shard)
    snaps, truth = ds.read("train", _one(1, 1, 2))
    np.testing.assert_array_equal(snaps[0], block(1, every_level=True).snapshots[1, 2])
    np.testing.assert_array_equal(truth[0], block(1, every_level=True).truth)


# what each damage of the shard file does, as the single-snapshot read must name it: a deleted
# shard reads as zeros (only the checksum sees it), a cut or zeroed one fails its index's CRC
DAMAGE = [(delete, r"map train/1: snapshots\[rollout \d, level \d\] does not match its checksum"),
          (truncate, r"map train/1: snapshots cannot be decoded \(ValueError: Stored and computed checksum"),
          (zero, r"map train/1: snapshots cannot be decoded")]


@pytest.mark.parametrize("damage, message", DAMAGE, ids=[d.__name__ for d, _ in DAMAGE])
@pytest.mark.parametrize("r, lv", [(0, 0), (1, 2)])
def test_one_snapshot_of_a_damaged_shard_raises(whole_store, damage, message, r, lv):
    damage(whole_store / SHARD)
    ds = SnapshotStore.open(whole_store)
    with pytest.raises(StoreDamagedError, match=message) as err:
        ds.read("train", _one(1, r, lv))
    assert "\n" not in str(err.value) and str(whole_store) in str(err.value)
    # the other maps still read, one snapshot at a time too, also in one call with map 1
    snaps, _ = ds.read("train", _one(2, r, lv))
    np.testing.assert_array_equal(snaps[0], block(2, every_level=True).snapshots[r, lv])
    with pytest.raises(DataError, match="map train/1"):
        ds.read("train", np.array([[0, r, lv], [1, r, lv], [2, r, lv]]))


def test_another_maps_shard_in_its_place_is_found(whole_store):
    # a valid shard that decodes fine but holds map 2's pixels: only the checksums see it
    shutil.copyfile(whole_store / "train/snapshots/c/2/0/0/0/0", whole_store / SHARD)
    ds = SnapshotStore.open(whole_store)
    for r in range(2):
        for lv in range(len(LEVELS)):
            with pytest.raises(StoreDamagedError, match=rf"snapshots\[rollout {r}, level {lv}\] does not match"):
                ds.read("train", _one(1, r, lv))


def test_one_changed_snapshot_is_refused_and_its_siblings_still_read(whole_store):
    other = block(0, every_level=True).snapshots[0, 0]
    zarr.open_group(str(whole_store), mode="r+")["train"]["snapshots"][1, 1, 0] = other
    ds = SnapshotStore.open(whole_store)
    with pytest.raises(StoreDamagedError, match=r"map train/1: snapshots\[rollout 1, level 0\]"):
        ds.read("train", _one(1, 1, 0))
    want = block(1, every_level=True).snapshots
    for r, lv in ((0, 0), (1, 1), (0, 2)):
        np.testing.assert_array_equal(ds.read("train", _one(1, r, lv))[0][0], want[r, lv])
    assert [(d.first, d.array) for d in ds.verify()] == [(1, "snapshots[rollout 1, level 0]")]
