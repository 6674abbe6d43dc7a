"""The single writer: resume checks, idempotent rewrites, buffered rows written ``done`` last,
its shard encoding equal to zarr's, damaged maps reset on resume, one writer at a time (a lock
that a kill -9 does not leave stuck)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
import zarr

from genexplore.cli import main
from genexplore.core.fileio import LockedError, exclusive_lock
from genexplore.datagen.store import SnapshotStore, StoreWriter, lock_file
from tests.helpers.store import ATTRS, WHOLE_MAPS, block, layout, truncate, zero


def test_reopen_accepts_same_config_and_refuses_another(store):
    with StoreWriter.open_or_create(store, [layout()], ATTRS) as writer:
        assert writer.done("train").tolist() == [True, False, True, True]
    other = json.loads(json.dumps(ATTRS))
    other["config"]["seed"] = 4
    with pytest.raises(ValueError, match=r"different config \(config.seed: stored"):
        StoreWriter.open_or_create(store, [layout()], other)
    with pytest.raises(ValueError, match=r"different config \(town_version: stored .town-test., asked .town-v9.\)"):
        StoreWriter.open_or_create(store, [layout()], {**ATTRS, "town_version": "town-v9"})


def test_rewrite_is_idempotent_and_partial_files_are_cleaned(store):
    part = store / "train" / "truth" / "c" / "1" / "0" / "0.deadbeef.partial"
    part.parent.mkdir(parents=True, exist_ok=True)
    part.write_bytes(b"half a chunk")
    with StoreWriter.open_or_create(store, [layout()], ATTRS) as writer:
        assert not part.exists()
        writer.write_map("train", block(2))  # a restart rewrites an un-flagged map: same data
    ds = SnapshotStore.open(store)
    np.testing.assert_array_equal(ds.read("train", np.array([[2, 1, 1]]))[0][0],
                                  block(2).snapshots[1, 1])
    assert not list(store.parent.glob(".ds.zarr.creating-*"))


def test_write_rejects_wrong_shapes(store):
    with StoreWriter.open_or_create(store, [layout()], ATTRS) as writer:
        with pytest.raises(ValueError, match="snapshots shape"):
            writer.write_map("train", block(1, n_rollouts=3))
        assert not writer.done("train")[1]


def _files(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_the_writers_shard_encoding_gives_zarrs_bytes(tmp_path, monkeypatch):
    """The writer encodes a map's snapshot shard itself; the files equal zarr's own."""
    from genexplore.datagen.store import writer as writer_module

    blocks = [block(m, seed=4) for m in range(4)]
    fast, slow = tmp_path / "fast.zarr", tmp_path / "slow.zarr"
    with StoreWriter.open_or_create(fast, [layout()], ATTRS) as writer:
        assert writer_module._ShardEncoder.for_array(writer._split("train")["snapshots"]) is not None
        for b in blocks:
            writer.write_map("train", b)
    monkeypatch.setattr(writer_module._ShardEncoder, "for_array", classmethod(lambda cls, arr: None))
    with StoreWriter.open_or_create(slow, [layout()], ATTRS) as writer:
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
        StoreWriter.open_or_create(path, [layout(n_maps=5)], ATTRS, flush_maps=0)
    writer = StoreWriter.open_or_create(path, [layout(n_maps=5)], ATTRS, flush_maps=3)
    for m in (0, 1):
        writer.write_map("train", block(m))
    # not flushed yet: a reader sees no map done (a crash now redoes maps 0 and 1)
    assert not SnapshotStore.open(path).done("train").any()
    writer.write_map("train", block(2))  # the third map flushes the buffer
    assert SnapshotStore.open(path).done("train").tolist() == [True, True, True, False, False]
    writer.write_map("train", block(4))
    assert writer.done("train").tolist() == [True, True, True, False, True]  # done() flushes
    writer.write_map("train", block(3))
    writer.close()  # close flushes too
    ds = SnapshotStore.open(path)
    assert ds.done("train").all() and ds.verify() == []
    np.testing.assert_array_equal(ds.coverage("train")[3], block(3).coverage)


def test_an_unclosed_default_writer_leaves_its_maps_done(tmp_path):
    path = tmp_path / "ds.zarr"
    writer = StoreWriter.open_or_create(path, [layout()], ATTRS)
    writer.write_map("train", block(1))
    assert SnapshotStore.open(path).done("train").tolist() == [False, True, False, False]
    writer.close()


# -- repair on resume -------------------------------------------------------------------------
def test_the_writer_resets_damaged_maps_on_resume(whole_store):
    store = whole_store
    (store / "train/truth/c/1/0/0").unlink()
    zero(store / "train/snapshots/c/2/0/0/0/0")
    with StoreWriter.open_or_create(store, [layout(n_maps=WHOLE_MAPS)], ATTRS) as writer:
        assert writer.done("train").tolist() == [True, False, False]
        assert [(d.first, d.array) for d in writer.repaired] == [(1, "truth"), (2, "snapshots")]
        for m in (1, 2):
            writer.write_map("train", block(m, every_level=True))
    ds = SnapshotStore.open(store)
    assert ds.verify() == []
    np.testing.assert_array_equal(ds.truth("train", 1), block(1, every_level=True).truth)


def test_a_damaged_small_chunk_is_written_afresh_on_resume(whole_store):
    store = whole_store
    zero(store / "train/done/c/0")
    with StoreWriter.open_or_create(store, [layout(n_maps=WHOLE_MAPS)], ATTRS) as writer:
        assert not writer.done("train").any()
        assert SnapshotStore.open(store).map_seeds("train").tolist() == [100, 101, 102]
        for m in range(WHOLE_MAPS):
            writer.write_map("train", block(m, every_level=True))
    assert SnapshotStore.open(store).verify() == []


def test_generate_regenerates_maps_that_fail_verification(tmp_path, capsys):
    from genexplore.core.config import save_config
    from genexplore.datagen.generate import DatasetConfig, SplitConfig, generate_dataset
    from genexplore.robot.lidar import LidarConfig
    from genexplore.world.town import TownConfig

    town = TownConfig(size_m=(16.0, 16.0), n_buildings=(1, 2), building_width_m=(4.0, 6.0),
                      building_depth_m=(3.0, 5.0), arm_thickness_m=(1.5, 2.5))
    cfg = DatasetConfig(seed=1, splits=(SplitConfig("train", 3, 1, (0.3, 0.6)),),
                        town=town, lidar=LidarConfig(range_m=5.0, n_rays=60))
    out = tmp_path / "ds.zarr"
    generate_dataset(cfg, out, workers=1, progress=False)
    reference = {k: np.asarray(v[:]) for k, v in zarr.open_group(str(out), mode="r")["train"]
                 .arrays()}
    (out / "train/truth/c/0/0/0").unlink()  # one missing chunk once read as 1.000 accuracy with exit 0
    truncate(out / "train/snapshots/c/2/0/0/0/0")
    config_file = save_config(tmp_path / "cfg.json", cfg)
    argv = ["dataset", "generate", "--config", str(config_file), "--out", str(out),
            "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    out_text, err = capsys.readouterr()
    assert "wrote 2 map(s)" in out_text and "1 map(s) were already done" in out_text
    assert err.count("regenerated: dataset store") == 2 and "map train/0: truth" in err
    assert SnapshotStore.open(out).verify() == []
    got = zarr.open_group(str(out), mode="r")["train"]
    for name, want in reference.items():
        np.testing.assert_array_equal(np.asarray(got[name][:]), want, err_msg=name)


# -- one writer at a time ---------------------------------------------------------------------
def test_a_second_writer_is_refused_at_once_naming_the_store(whole_store):
    store, whole = whole_store, [layout(n_maps=WHOLE_MAPS)]
    with StoreWriter.open_or_create(store, whole, ATTRS):
        with pytest.raises(LockedError, match=f"dataset store {store} is being written by "
                                              "another process"):
            StoreWriter.open_or_create(store, whole, ATTRS)
    with StoreWriter.open_or_create(store, whole, ATTRS) as writer:  # released: fine
        assert writer.done("train").all()
    assert lock_file(store) == store.parent / ".ds.zarr.lock"


def test_a_lock_left_by_a_killed_process_does_not_block(tmp_path):
    lock = tmp_path / ".x.lock"
    code = ("import sys, time\nfrom genexplore.core.fileio import exclusive_lock\n"
            f"with exclusive_lock({str(lock)!r}, 'x'):\n    print('held', flush=True)\n"
            "    time.sleep(60)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, env=env)
    try:
        assert proc.stdout.readline().strip() == b"held"
        with pytest.raises(LockedError, match="x is being written by another process"):
            with exclusive_lock(lock, "x"):
                pass
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert lock.exists()  # the stale file stays, and does not matter
    with exclusive_lock(lock, "x"):
        pass


@pytest.mark.slow
def test_two_generate_runs_on_one_new_out_never_ruin_it(tmp_path):
    """The issue's race: two runs on one new --out deleted each other's .creating-* folders."""
    from genexplore.core.config import save_config
    from genexplore.datagen.generate import DatasetConfig, SplitConfig
    from genexplore.robot.lidar import LidarConfig
    from genexplore.world.town import TownConfig

    town = TownConfig(size_m=(16.0, 16.0), n_buildings=(1, 2), building_width_m=(4.0, 6.0),
                      building_depth_m=(3.0, 5.0), arm_thickness_m=(1.5, 2.5))
    cfg = DatasetConfig(seed=1, splits=(SplitConfig("train", 4, 1, (0.3, 0.6)),),
                        town=town, lidar=LidarConfig(range_m=5.0, n_rays=60))
    config_file = save_config(tmp_path / "cfg.json", cfg)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join(sys.path)}
    for attempt in range(3):
        out = tmp_path / f"ds{attempt}.zarr"
        cmd = [sys.executable, "-m", "genexplore", "dataset", "generate", "--config",
               str(config_file), "--out", str(out), "--workers", "1", "--no-progress"]
        procs = [subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True) for _ in range(2)]
        results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
        codes = sorted(rc for rc, _, _ in results)
        assert codes in ([0, 0], [0, 2]), results
        for rc, _out, err in results:
            if rc == 2:  # refused at once, in one line naming the store
                assert err.strip() == (f"error: dataset store {out} is being written by another "
                                       f"process (lock {lock_file(out)}); wait for it to finish "
                                       "or stop it")
        ds = SnapshotStore.open(out)
        assert ds.done("train").all() and ds.verify() == []
        assert not list(tmp_path.glob(f".{out.name}.creating-*"))
