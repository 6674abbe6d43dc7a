"""A crash at any file write of the writer never leaves a map counted as finished without its
data: ``done`` is the last file a map's write touches.

Zarr writes each file atomically (a temporary name renamed into place), so the moments a
crash can fall between are the file writes.  The tests stop the writer at every one of them in
turn, in two ways: *killed* (that write and every later one fail, as when the process dies:
nothing more reaches the disk, not even what ``close`` would flush) and *one write fails* (an
``OSError`` from that write only; the ``with`` block's ``close`` then flushes what is buffered,
as the data engine's writer does on an error).  After each crash the store must verify clean,
every map it reads as done must hold exactly its block, and a resumed writer must finish the
rest without repairing anything.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import zarr.storage._local as zarr_local

from genexplore.datagen.store import SnapshotStore, StoreWriter
from tests.helpers.store import ATTRS, block, layout


class _Killed(BaseException):
    """The process died at this write (a BaseException: no ``except Exception`` stops it)."""


class _Faults:
    """Counts zarr's file writes (``zarr.storage._local._put``, every chunk and metadata file
    of a local store) and fails the ``at``-th one (0-based): ``kill`` fails every write from
    there on, else only that one raises ``OSError``."""

    def __init__(self, monkeypatch) -> None:
        self.n = 0
        self.at: int | None = None
        self.kill = False
        self.dead = False
        real = zarr_local._put

        def put(path, value, exclusive=False):
            k, self.n = self.n, self.n + 1
            if self.dead or (self.at is not None and k == self.at):
                if self.kill:
                    self.dead = True
                    raise _Killed(f"killed at write {k} ({path.name})")
                raise OSError(f"write {k} failed ({path.name})")
            return real(path, value, exclusive=exclusive)

        monkeypatch.setattr(zarr_local, "_put", put)

    def arm(self, at: int | None, kill: bool) -> None:
        self.n, self.at, self.kill, self.dead = 0, at, kill, False


def _write_maps(path, n_maps: int, flush_maps: int) -> None:
    """What the data engine does: one writer, every map in turn, closed at the end."""
    with StoreWriter.open_or_create(path, [layout(n_maps=n_maps)], ATTRS, flush_maps=flush_maps) as writer:
        for m in range(n_maps):
            writer.write_map("train", block(m))


def _empty_store(path, n_maps: int):
    """A freshly created store with no map written (copied for every crash)."""
    StoreWriter.open_or_create(path, [layout(n_maps=n_maps)], ATTRS).close()
    return path


def _assert_done_maps_whole(path) -> np.ndarray:
    ds = SnapshotStore.open(path)
    assert ds.verify() == []  # no map is done with missing, stale or partial data
    done = ds.done("train")
    for m in np.flatnonzero(done).tolist():
        want = block(m)
        np.testing.assert_array_equal(ds.truth("train", m), want.truth)
        np.testing.assert_array_equal(ds.labels("train", m), want.labels)
        np.testing.assert_array_equal(ds.map_snapshots("train", m), want.snapshots)
        np.testing.assert_array_equal(ds.coverage("train")[m], want.coverage)
        np.testing.assert_array_equal(ds.valid("train")[m], want.valid)
    return done


@pytest.mark.parametrize("kill", [True, False], ids=["killed", "one-write-fails"])
@pytest.mark.parametrize("flush_maps, n_maps", [(1, 2), (2, 3)])
def test_a_crash_at_any_write_never_counts_a_map_without_its_data(tmp_path, monkeypatch, kill, flush_maps,
                                                                  n_maps):
    empty_store = _empty_store(tmp_path / "empty.zarr", n_maps)
    faults = _Faults(monkeypatch)
    faults.arm(None, kill)
    clean = tmp_path / "clean.zarr"
    shutil.copytree(empty_store, clean)
    _write_maps(clean, n_maps, flush_maps)
    n_writes = faults.n
    assert n_writes >= n_maps * 4  # truth, labels, snapshots and done at least, per map
    done_counts = set()
    for at in range(n_writes):
        path = tmp_path / f"crash-{at}.zarr"
        shutil.copytree(empty_store, path)
        faults.arm(at, kill)
        with pytest.raises((_Killed, OSError)):
            _write_maps(path, n_maps, flush_maps)
        faults.arm(None, kill)  # the disk works again: read what the crash left
        done = _assert_done_maps_whole(path)
        done_counts.add(int(done.sum()))
        # a resumed writer finds nothing to repair, and finishes exactly the maps not done
        with StoreWriter.open_or_create(path, [layout(n_maps=n_maps)], ATTRS) as writer:
            assert writer.repaired == []
            assert writer.done("train").tolist() == done.tolist()
            for m in np.flatnonzero(~done).tolist():
                writer.write_map("train", block(m))
        ds = SnapshotStore.open(path)
        assert ds.verify() == [] and ds.done("train").all()
        shutil.rmtree(path)
    # some crashes fell before the first done flag, some after one
    assert 0 in done_counts and max(done_counts) >= 1


def test_the_last_write_of_a_map_is_its_done_flag(tmp_path, monkeypatch):
    """With one map per flush, the file written right before a map reads as done is a chunk of
    ``done`` (and nothing of that map is written after it)."""
    written: list[str] = []
    real = zarr_local._put

    def put(path, value, exclusive=False):
        written.append(str(path.relative_to(store)))
        return real(path, value, exclusive=exclusive)

    store = _empty_store(tmp_path / "ds.zarr", 3)
    monkeypatch.setattr(zarr_local, "_put", put)
    with StoreWriter.open_or_create(store, [layout(n_maps=3)], ATTRS) as writer:
        for m in range(3):
            written.clear()
            writer.write_map("train", block(m))
            assert written[-1] == "train/done/c/0", written
            names = [w.split("/")[1] for w in written]
            assert names.count("done") == 1
            assert {"truth", "labels", "snapshots", "coverage", "checksum"} <= set(names[:-1])
