"""Chunk files that are not regular files, or larger than their chunk may be, are damage: found
at once (never read for ever, never blocking), and a resume repairs them."""

from __future__ import annotations

import os
import shutil
import threading

import numpy as np
import pytest

from genexplore.cli import main
from genexplore.core.errors import DataError
from genexplore.datagen.generate import generate_dataset
from genexplore.datagen.store import SnapshotStore, StoreWriter
from genexplore.datagen.store.files import chunk_bound, zstd_bound
from tests.helpers.datasets import tiny_dataset_config
from tests.helpers.store import ATTRS, WHOLE_MAPS, H, W, block, layout

TRUTH = "train/truth/c/1/0/0"
SHARD = "train/snapshots/c/1/0/0/0/0"
DONE = "train/done/c/0"


def _to_dev_zero(path):
    path.unlink()
    path.symlink_to("/dev/zero")


def _to_fifo(path):
    path.unlink()
    os.mkfifo(path)


def _to_folder(path):
    path.unlink()
    path.mkdir()
    (path / "inside").write_bytes(b"x")


def _to_huge(path):
    with path.open("r+b") as fh:  # sparse: costs no disk, but 1 GiB if it were read
        fh.truncate(1 << 30)


def _to_symlinked_copy(path):
    copy = path.with_name("elsewhere")
    shutil.copy(path, copy)
    path.unlink()
    path.symlink_to(copy)


DAMAGE = {
    "symlink to /dev/zero": (_to_dev_zero, "is a symbolic link, not a regular file"),
    "fifo": (_to_fifo, "is not a regular file (a device, fifo or socket)"),
    "folder": (_to_folder, "is a folder, not a regular file"),
    "huge sparse file": (_to_huge, "holds 1073741824 bytes, more than its chunk may"),
    "symlink to a copy": (_to_symlinked_copy, "is a symbolic link, not a regular file"),
}


def _verify_in_time(path, seconds=60.0):
    """``verify`` of the store, failing the test (not hanging it) if it does not end in time."""
    result: dict = {}

    def run():
        try:
            result["damage"] = SnapshotStore.open(path).verify()
        except BaseException as exc:  # reported below
            result["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "verify blocked or read without bound"
    if "error" in result:
        raise result["error"]
    return result["damage"]


@pytest.mark.parametrize("chunk", [TRUTH, SHARD])
@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_chunk_that_is_no_regular_file_is_damage_found_at_once(whole_store, chunk, damage):
    do, problem = DAMAGE[damage]
    do(whole_store / chunk)
    found = _verify_in_time(whole_store)
    assert [(d.split, d.first, d.array) for d in found] == [("train", 1, chunk.split("/")[1])]
    assert problem in found[0].problem and str(whole_store / chunk) in found[0].problem
    ds = SnapshotStore.open(whole_store)
    with pytest.raises(DataError, match="map train/1: .*" + problem.split(",")[0].replace("(", r"\(")):
        if chunk == TRUTH:
            ds.truth("train", 1)
        else:  # one snapshot alone: a partial read of the shard
            ds.read("train", np.array([[1, 0, 0]]))
    ds.truth("train", 0)  # the other maps still read


@pytest.mark.parametrize("damage", ["symlink to /dev/zero", "fifo", "folder"])
def test_a_small_chunk_that_is_no_regular_file_is_damage(whole_store, damage):
    DAMAGE[damage][0](whole_store / DONE)
    found = _verify_in_time(whole_store)
    assert [(d.first, d.end, d.array) for d in found] == [(0, WHOLE_MAPS, "done")]
    assert "not a regular file" in found[0].problem


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_the_resume_repairs_every_kind_of_chunk_file(whole_store, damage):
    for chunk in (TRUTH, SHARD, DONE):
        DAMAGE[damage][0](whole_store / chunk)
    with StoreWriter.open_or_create(whole_store, [layout(n_maps=WHOLE_MAPS)], ATTRS) as writer:
        assert writer.repaired
        for m in range(WHOLE_MAPS):
            if not writer.done("train")[m]:
                writer.write_map("train", block(m, every_level=True))
    ds = SnapshotStore.open(whole_store)
    assert ds.verify() == [] and ds.done("train").all()
    np.testing.assert_array_equal(ds.truth("train", 1), block(1).truth)
    for chunk in (TRUTH, SHARD, DONE):
        assert (whole_store / chunk).is_file() and not (whole_store / chunk).is_symlink()


def test_generate_repairs_a_chunk_that_became_a_folder(tmp_path, capsys):
    cfg = tiny_dataset_config(seed=0, n_train=2, n_test=1)
    path = tmp_path / "ds.zarr"
    generate_dataset(cfg, path, workers=1, progress=False)
    before = (path / "train/truth/c/1/0/0").read_bytes()
    _to_folder(path / "train/truth/c/1/0/0")
    assert main(["dataset", "verify", str(path), "--no-progress"]) == 2
    out = capsys.readouterr().out
    assert "map train/1: truth chunk file" in out and "is a folder" in out
    generate_dataset(cfg, path, workers=1, progress=False)  # what the message advises
    assert main(["dataset", "verify", str(path), "--no-progress"]) == 0
    assert (path / "train/truth/c/1/0/0").read_bytes() == before


@pytest.mark.parametrize("n", [1, H * W, 300_000])
def test_the_chunk_bound_holds_zstds_worst_case(n):
    from numcodecs import Zstd

    noise = np.random.default_rng(n).integers(0, 256, n, dtype=np.uint8)  # incompressible
    assert len(Zstd(level=3).encode(noise)) <= zstd_bound(n)
    assert chunk_bound((1, 2, 3, H, W), (1, 1, 1, H, W), 1) == 6 * (zstd_bound(H * W) + 16) + 4
    assert chunk_bound((1, H, W), (1, H, W), 4) == zstd_bound(4 * H * W)
