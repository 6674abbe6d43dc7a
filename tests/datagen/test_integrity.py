"""A damaged store never becomes a number: checksums on every read, verify, repair on resume,
one writer at a time (a lock that a kill -9 does not leave stuck)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import zarr

from genexplore.cli import main
from genexplore.core.errors import DataError
from genexplore.core.fileio import LockedError, exclusive_lock
from genexplore.datagen.dataset import (
    DATASET_FORMAT,
    Damage,
    MapBlock,
    SnapshotStore,
    SplitLayout,
    StoreDamagedError,
    StoreWriter,
    lock_file,
)
from tests.helpers.predictors import write_tiny_store

H, W = 12, 10
LEVELS = (0.2, 0.5, 0.8)


def _layout(name="train", n_maps=3, n_rollouts=2):
    return SplitLayout(name=name, n_maps=n_maps, n_rollouts=n_rollouts, levels=LEVELS,
                       shape=(H, W), resolution_m=0.5, split_key=7,
                       map_seeds=np.arange(100, 100 + n_maps, dtype=np.uint64))


def _block(m, n_rollouts=2):
    rng = np.random.default_rng(m)
    truth = rng.integers(1, 3, (H, W)).astype(np.uint8)
    snaps = rng.integers(0, 3, (n_rollouts, len(LEVELS), H, W)).astype(np.uint8)
    valid = np.ones((n_rollouts, len(LEVELS)), dtype=bool)
    cov = np.tile(np.asarray(LEVELS, np.float32), (n_rollouts, 1))
    return MapBlock(map_index=m, truth=truth, labels=(truth == 2).astype(np.int32) * (m + 1),
                    snapshots=snaps, coverage=cov, time_s=np.ones_like(cov), valid=valid)


ATTRS = {"town_version": "town-test", "config": {"seed": 3}, "seed": 3}


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    path = tmp_path_factory.mktemp("pristine") / "ds.zarr"
    with StoreWriter.open_or_create(path, [_layout()], ATTRS) as writer:
        for m in range(3):
            writer.write_map("train", _block(m))
    return path


@pytest.fixture
def store(pristine, tmp_path):
    path = tmp_path / "ds.zarr"
    shutil.copytree(pristine, path)
    return path


def _delete(path: Path) -> None:
    path.unlink()


def _truncate(path: Path) -> None:
    with path.open("r+b") as f:
        f.truncate(path.stat().st_size // 2)


def _zero(path: Path) -> None:
    path.write_bytes(b"\0" * path.stat().st_size)


# what each damage does and how the reader must name it
DAMAGE = [
    ("train/truth/c/1/0/0", _delete, "map train/1: truth does not match its checksum"),
    ("train/truth/c/1/0/0", _truncate, "map train/1: truth cannot be decoded"),
    ("train/truth/c/1/0/0", _zero, "map train/1: truth cannot be decoded"),
    ("train/labels/c/1/0/0", _zero, "map train/1: labels cannot be decoded"),
    ("train/snapshots/c/1/0/0/0/0", _delete, r"map train/1: snapshots\[rollout 0, level 0\] "
                                             "does not match its checksum"),
    ("train/snapshots/c/1/0/0/0/0", _truncate, "map train/1: snapshots cannot be decoded "
                                               r"\(ValueError: Stored and computed checksum do "
                                               r"not match\)"),
    ("train/snapshots/c/1/0/0/0/0", _zero, "map train/1: snapshots cannot be decoded"),
    ("train/done/c/0", _delete, "maps train/0-2: done chunk c/0 is missing"),
    ("train/coverage/c/0/0/0", _zero, "maps train/0-2: coverage chunk c/0/0/0 cannot be decoded"),
    ("train/snapshot_checksum/c/0/0/0", _delete, "maps train/0-2: snapshot_checksum chunk"),
]


def test_a_whole_store_verifies_and_reads(store, capsys):
    ds = SnapshotStore.open(store)
    assert ds.attrs["format"] == DATASET_FORMAT and ds.verify() == []
    snaps, truth = ds.read("train", ds.index("train"))
    assert snaps.shape == (3 * 2 * 3, H, W)
    np.testing.assert_array_equal(ds.map_snapshots("train", 2), _block(2).snapshots)
    assert main(["dataset", "verify", str(store), "--no-progress"]) == 0
    assert "all 3 finished map(s) match their checksums" in capsys.readouterr().out


@pytest.mark.parametrize("chunk, damage, message", DAMAGE,
                         ids=[f"{d.__name__[1:]}-{c}" for c, d, _ in DAMAGE])
def test_damage_is_refused_with_one_line_naming_the_map_and_array(store, chunk, damage, message,
                                                                  capsys):
    from genexplore.predictors.data import read_by_map

    damage(store / chunk)
    every_row = np.argwhere(np.ones((3, 2, len(LEVELS)), bool))
    # what evaluation (index, read) and training (read_by_map) do
    with pytest.raises(DataError, match=message) as err:
        ds = SnapshotStore.open(store)
        ds.read("train", ds.index("train"))
        [ds.labels("train", m) for m in range(3)]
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


def test_the_training_reader_refuses_a_missing_chunk(store):
    from genexplore.predictors.data import SnapshotBatches

    (store / "train/snapshots/c/0/0/0/0/0").unlink()
    batches = SnapshotBatches(store, resolution=16, batch_size=4, seed=0)
    with pytest.raises(StoreDamagedError, match="map train/0: snapshots"):
        for _ in range(batches.batches_per_epoch):
            batches.next_batch()


def test_a_changed_chunk_is_found(store):
    # a valid chunk with other content (not zeros, decodes fine): only the checksum sees it
    zarr.open_group(str(store), mode="r+")["train"]["truth"][2] = _block(0).truth
    with pytest.raises(StoreDamagedError, match="map train/2: truth does not match"):
        SnapshotStore.open(store).truth("train", 2)


def test_unfinished_maps_cannot_be_read(tmp_path):
    path = tmp_path / "ds.zarr"
    with StoreWriter.open_or_create(path, [_layout()], ATTRS) as writer:
        writer.write_map("train", _block(0))
    ds = SnapshotStore.open(path)
    assert ds.verify() == [] and ds.done("train").tolist() == [True, False, False]
    with pytest.raises(DataError, match="map train/1 is not finished"):
        ds.read("train", np.array([[1, 0, 0]]))


def test_an_old_format_store_is_refused_with_regenerate_advice(store):
    root = zarr.open_group(str(store), mode="r+")
    root.attrs["format"] = "genexplore-dataset-v1"
    with pytest.raises(DataError, match="old format 'genexplore-dataset-v1'.*regenerate"):
        SnapshotStore.open(store)


def test_the_writer_resets_damaged_maps_on_resume(store):
    (store / "train/truth/c/1/0/0").unlink()
    _zero(store / "train/snapshots/c/2/0/0/0/0")
    with StoreWriter.open_or_create(store, [_layout()], ATTRS) as writer:
        assert writer.done("train").tolist() == [True, False, False]
        assert [(d.first, d.array) for d in writer.repaired] == [(1, "truth"), (2, "snapshots")]
        for m in (1, 2):
            writer.write_map("train", _block(m))
    ds = SnapshotStore.open(store)
    assert ds.verify() == []
    np.testing.assert_array_equal(ds.truth("train", 1), _block(1).truth)


def test_a_damaged_small_chunk_is_written_afresh_on_resume(store):
    _zero(store / "train/done/c/0")
    with StoreWriter.open_or_create(store, [_layout()], ATTRS) as writer:
        assert not writer.done("train").any()
        assert SnapshotStore.open(store).map_seeds("train").tolist() == [100, 101, 102]
        for m in range(3):
            writer.write_map("train", _block(m))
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
    (out / "train/truth/c/0/0/0").unlink()  # the example: 1.000 accuracy, exit 0
    _truncate(out / "train/snapshots/c/2/0/0/0/0")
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
def test_a_second_writer_is_refused_at_once_naming_the_store(store):
    with StoreWriter.open_or_create(store, [_layout()], ATTRS):
        with pytest.raises(LockedError, match=f"dataset store {store} is being written by "
                                              "another process"):
            StoreWriter.open_or_create(store, [_layout()], ATTRS)
    with StoreWriter.open_or_create(store, [_layout()], ATTRS) as writer:  # released: fine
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


def test_the_reader_configs_use_the_shared_validators(pristine):
    from genexplore.predictors.data import DataConfig, SnapshotBatches

    assert DataConfig(maps_per_chunk=np.int64(2)).maps_per_chunk == 2  # numpy ints pass
    with pytest.raises(ValueError, match=r"maps_per_chunk must be an integer in \[1, inf\]"):
        DataConfig(maps_per_chunk=True)  # bools do not
    with pytest.raises(ValueError, match="level must be a number"):
        DataConfig(levels=("a",))
    with pytest.raises(ValueError, match=r"batch_size must be an integer in \[1, inf\]"):
        SnapshotBatches(pristine, resolution=16, batch_size=0, seed=0)
