"""The reader: index and read as stored, and a damaged store never becomes a number
(checksums on every read, verify lists the damage, one error line naming map and array)."""

from __future__ import annotations

import numpy as np
import pytest
import zarr

from genexplore.cli import main
from genexplore.core.errors import DataError
from genexplore.datagen.store import (
    DATASET_FORMAT,
    Damage,
    SnapshotStore,
    StoreDamagedError,
    StoreWriter,
)
from tests.helpers.predictors import write_tiny_store
from tests.helpers.store import (
    ATTRS,
    LEVELS,
    WHOLE_MAPS,
    H,
    W,
    block,
    delete,
    layout,
    truncate,
    zero,
)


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
        b = block(int(m))
        np.testing.assert_array_equal(snaps[k], b.snapshots[r, lv])
        np.testing.assert_array_equal(truth[k], b.truth)
    assert ds.read("train", np.zeros((0, 3), np.int64))[0].shape == (0, H, W)
    with pytest.raises(ValueError, match="rollout 5 out of range"):
        ds.read("train", np.array([[0, 5, 0]]))
    with pytest.raises(ValueError, match=r"\[B, 3\]"):
        ds.read("train", np.array([0, 0, 0]))


def test_summary_counts(store):
    s = SnapshotStore.open(store).summary()
    train = s["splits"]["train"]
    assert train["done_maps"] == 3 and train["n_maps"] == 4 and train["snapshots"] == 15
    assert [lv["snapshots"] for lv in train["levels"]] == [6, 6, 3]
    assert train["levels"][2]["missing"] == 3
    assert train["levels"][0]["mean_coverage"] == pytest.approx(0.21)
    assert s["splits"]["test"]["snapshots"] == 2 and s["size_bytes"] > 0


# -- damage -----------------------------------------------------------------------------------
# what each damage does and how the reader must name it
DAMAGE = [
    ("train/truth/c/1/0/0", delete, "map train/1: truth does not match its checksum"),
    ("train/truth/c/1/0/0", truncate, "map train/1: truth cannot be decoded"),
    ("train/truth/c/1/0/0", zero, "map train/1: truth cannot be decoded"),
    ("train/labels/c/1/0/0", zero, "map train/1: labels cannot be decoded"),
    ("train/snapshots/c/1/0/0/0/0", delete, r"map train/1: snapshots\[rollout 0, level 0\] "
                                            "does not match its checksum"),
    ("train/snapshots/c/1/0/0/0/0", truncate, "map train/1: snapshots cannot be decoded "
                                              r"\(ValueError: Stored and computed checksum do "
                                              r"not match\)"),
    ("train/snapshots/c/1/0/0/0/0", zero, "map train/1: snapshots cannot be decoded"),
    ("train/done/c/0", delete, "maps train/0-2: done chunk c/0 is missing"),
    ("train/coverage/c/0/0/0", zero, "maps train/0-2: coverage chunk c/0/0/0 cannot be decoded"),
    ("train/snapshot_checksum/c/0/0/0", delete, "maps train/0-2: snapshot_checksum chunk"),
]


def test_a_whole_store_verifies_and_reads(whole_store, capsys):
    ds = SnapshotStore.open(whole_store)
    assert ds.attrs["format"] == DATASET_FORMAT and ds.verify() == []
    snaps, truth = ds.read("train", ds.index("train"))
    assert snaps.shape == (WHOLE_MAPS * 2 * 3, H, W)
    np.testing.assert_array_equal(ds.map_snapshots("train", 2), block(2, every_level=True).snapshots)
    assert main(["dataset", "verify", str(whole_store), "--no-progress"]) == 0
    assert "all 3 finished map(s) match their checksums" in capsys.readouterr().out


@pytest.mark.parametrize("chunk, damage, message", DAMAGE,
                         ids=[f"{d.__name__}-{c}" for c, d, _ in DAMAGE])
def test_damage_is_refused_with_one_line_naming_the_map_and_array(whole_store, chunk, damage,
                                                                  message, capsys):
    from genexplore.predictors.data import read_by_map

    store = whole_store
    damage(store / chunk)
    every_row = np.argwhere(np.ones((WHOLE_MAPS, 2, len(LEVELS)), bool))
    # what evaluation (index, read) and training (read_by_map) do
    with pytest.raises(DataError, match=message) as err:
        ds = SnapshotStore.open(store)
        ds.read("train", ds.index("train"))
        [ds.labels("train", m) for m in range(WHOLE_MAPS)]
    if "labels" not in chunk:  # training reads no labels
        with pytest.raises(DataError, match=message):
            read_by_map(SnapshotStore.open(store), "train", every_row)
    text = str(err.value)
    assert "\n" not in text and str(store) in text and "dataset generate" in text
    # verify lists exactly that damage and fails with one error line
    found = SnapshotStore.open(store).verify()
    assert len(found) == 1 and isinstance(found[0], Damage)
    assert main(["dataset", "verify", str(store), "--no-progress"]) == 2
    out, err_text = capsys.readouterr()
    assert len(out.strip().splitlines()) == 1 and str(store) in out
    assert len(err_text.strip().splitlines()) == 1 and "1 damaged part(s)" in err_text


def test_the_training_reader_refuses_a_missing_chunk(whole_store):
    from genexplore.predictors.data import SnapshotBatches

    (whole_store / "train/snapshots/c/0/0/0/0/0").unlink()
    batches = SnapshotBatches(whole_store, resolution=16, batch_size=4, seed=0)
    with pytest.raises(StoreDamagedError, match="map train/0: snapshots"):
        for _ in range(batches.batches_per_epoch):
            batches.next_batch()


def test_a_changed_chunk_is_found(whole_store):
    # a valid chunk with other content (not zeros, decodes fine): only the checksum sees it
    zarr.open_group(str(whole_store), mode="r+")["train"]["truth"][2] = block(0).truth
    with pytest.raises(StoreDamagedError, match="map train/2: truth does not match"):
        SnapshotStore.open(whole_store).truth("train", 2)


def test_unfinished_maps_cannot_be_read(tmp_path):
    path = tmp_path / "ds.zarr"
    with StoreWriter.open_or_create(path, [layout(n_maps=3)], ATTRS) as writer:
        writer.write_map("train", block(0))
    ds = SnapshotStore.open(path)
    assert ds.verify() == [] and ds.done("train").tolist() == [True, False, False]
    with pytest.raises(DataError, match="map train/1 is not finished"):
        ds.read("train", np.array([[1, 0, 0]]))


@pytest.mark.slow
def test_tiny_predictor_store_evaluates_then_refuses_after_damage(tmp_path, capsys):
    """``predictor evaluate`` on a store with a deleted truth chunk: one line, exit 2 (before:
    unknown-cell accuracy 1.000, exit 0)."""
    path = write_tiny_store(tmp_path / "tiny.zarr")
    argv = ["predictor", "evaluate", "--data", str(path), "--models", "prior", "--out",
            str(tmp_path / "eval"), "--threads", "1", "--no-progress"]
    assert main(argv) == 0
    capsys.readouterr()
    (path / "test/truth/c/0/0/0").unlink()
    argv[argv.index(str(tmp_path / "eval"))] = str(tmp_path / "eval2")
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert err.strip().splitlines() == [
        f"error: dataset store {path}: map test/0: truth does not match its checksum (a "
        "missing, zeroed or changed chunk); rerun `genexplore dataset generate` with the same "
        "options to regenerate it"]
    assert "Accuracy" not in out
