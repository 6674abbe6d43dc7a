"""Store metadata: covered by checksums, damage is one line in every reader, and the store's
layout (a deleted split, deleted arrays) is checked, not taken from what is on disk."""

from __future__ import annotations

import json
import re
import shutil
import warnings

import numpy as np
import pytest

from genexplore.cli import main
from genexplore.core.errors import DataError, InputError
from genexplore.datagen.generate import generate_dataset
from genexplore.datagen.store import SnapshotStore, StoreWriter
from genexplore.datagen.store.files import METADATA_CHECKSUMS, StoreWarning
from tests.helpers.datasets import tiny_dataset_config
from tests.helpers.store import ATTRS, LEVELS, block, layout


def _edit(path, change):
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def _set(key, value):
    return lambda doc: doc["attributes"].__setitem__(key, value)


EDITS = {
    # reversed: the schema's own rule (levels increase) finds it, checksums or not
    "reversed levels": ("train/zarr.json", _set("levels", list(LEVELS[::-1])),
                        r"attribute 'levels' is \[0.8, 0.5, 0.2\], not a list of strictly increasing"),
    # consistent edits only the metadata checksums can find
    "other levels": ("train/zarr.json", _set("levels", [0.2, 0.6, 0.8]),
                     r"attribute 'levels' of split 'train' .*train/zarr.json\) does not match its "
                     "metadata checksum"),
    "resolution": ("train/zarr.json", _set("resolution_m", 0.25),
                   r"attribute 'resolution_m' of split 'train' .* does not match its metadata checksum"),
    "root seed": ("zarr.json", _set("seed", 4),
                  r"root attribute 'seed' .* does not match its metadata checksum"),
    "codec level": ("train/truth/zarr.json",
                    lambda d: d["codecs"][1]["configuration"].__setitem__("level", 5),
                    r"the metadata of array train/truth .* does not match its metadata checksum"),
}


@pytest.mark.parametrize("edit", list(EDITS))
def test_edited_metadata_fails_verify_with_one_line(whole_store, capsys, edit):
    file, change, message = EDITS[edit]
    _edit(whole_store / file, change)
    assert main(["dataset", "verify", str(whole_store), "--no-progress"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith(f"error: dataset store {whole_store}: "), line
    assert re.search(message, line), line
    with pytest.raises(DataError):
        SnapshotStore.open(whole_store)


def test_edited_levels_are_refused_by_evaluate_train_and_resume(whole_store, tmp_path, capsys):
    _edit(whole_store / "train/zarr.json", _set("levels", [0.2, 0.6, 0.8]))
    for argv in (["predictor", "evaluate", "--data", str(whole_store), "--split", "train",
                  "--models", "prior", "--out", str(tmp_path / "eval"), "--no-progress"],
                 ["predictor", "train", "--model", "lama", "--data", str(whole_store),
                  "--out", str(tmp_path / "run"), "--no-progress"]):
        assert main(argv) == 2, argv
        line = _one_error_line(capsys)
        assert f"dataset store {whole_store}" in line and "'levels'" in line, line
    assert not (tmp_path / "eval").exists()
    with pytest.raises(DataError, match="'levels' of split 'train'"):
        StoreWriter.open_or_create(whole_store, [layout(n_maps=3)], ATTRS)


def test_the_checksums_are_written_at_creation_and_cover_every_split_and_array(whole_store):
    root = json.loads((whole_store / "zarr.json").read_text())["attributes"]
    sums = root[METADATA_CHECKSUMS]
    assert {"format", "config", "seed", "town_version", "train/levels", "train/n_rollouts",
            "train/shape", "train/resolution_m", "train/snapshots", "train/done"} <= set(sums)
    assert all(len(v) == 16 for v in sums.values())


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    cfg = tiny_dataset_config(seed=0, n_train=2, n_test=1)
    path = tmp_path_factory.mktemp("gen") / "ds.zarr"
    generate_dataset(cfg, path, workers=1, progress=False)
    return cfg, path


@pytest.fixture
def gen_copy(generated, tmp_path):
    cfg, path = generated
    copy = tmp_path / "ds.zarr"
    shutil.copytree(path, copy)
    return cfg, copy


@pytest.mark.parametrize("damage", ["test split", "snapshot arrays"])
def test_a_deleted_split_or_arrays_fail_verify_and_resume_with_one_line(gen_copy, capsys, damage):
    cfg, path = gen_copy
    if damage == "test split":
        shutil.rmtree(path / "test")
        want = "split 'test' is missing"
    else:
        for split in ("train", "test"):
            shutil.rmtree(path / split / "snapshots")
        want = "snapshots/zarr.json is missing"
    assert main(["dataset", "verify", str(path), "--no-progress"]) == 2
    line = _one_error_line(capsys)
    assert want in line and f"dataset store {path}" in line, line
    with pytest.raises(DataError, match=want):  # not a KeyError
        generate_dataset(cfg, path, workers=1, progress=False)


METADATA_DAMAGE = {
    "root not JSON": ("zarr.json", lambda p: p.write_text('{"attributes": '),
                      "zarr.json is not valid JSON"),
    "split not JSON": ("train/zarr.json", lambda p: p.write_bytes(b"\x00" * 40),
                       "train/zarr.json is not"),
    "array not JSON": ("train/snapshots/zarr.json", lambda p: p.write_text("[1, 2"),
                       "train/snapshots/zarr.json is not valid JSON"),
    "attributes removed": ("train/zarr.json",
                           lambda p: _edit(p, lambda d: d.__setitem__("attributes", {})),
                           "train/zarr.json lacks the attribute(s) 'levels', 'n_maps'"),
    "one attribute removed": ("train/zarr.json",
                              lambda p: _edit(p, lambda d: d["attributes"].pop("n_rollouts")),
                              "lacks the attribute(s) 'n_rollouts'"),
    "edited shape": ("train/snapshots/zarr.json",
                     lambda p: _edit(p, lambda d: d.__setitem__("shape", [2, 2, 2, 40, 40])),
                     "train/snapshots/zarr.json: shape (2, 2, 2, 40, 40) does not fit"),
    "huge shape": ("train/zarr.json", lambda p: _edit(p, _set("shape", [10**9, 10**9])),
                   "attribute 'shape' is [1000000000, 1000000000], not [H, W] cells"),
    "huge n_maps": ("train/zarr.json", lambda p: _edit(p, _set("n_maps", 10**15)),
                    "attribute 'n_maps' is 1000000000000000, not an integer in 1..1000000"),
    "a folder as metadata": ("train/zarr.json",
                             lambda p: (p.unlink(), p.mkdir()), "train/zarr.json is a folder"),
    "checksums malformed": ("zarr.json", lambda p: _edit(p, _set(METADATA_CHECKSUMS, [1])),
                            f"attribute {METADATA_CHECKSUMS!r}"),
}


@pytest.mark.parametrize("damage", list(METADATA_DAMAGE))
def test_damaged_metadata_is_one_input_error_line_naming_the_file(gen_copy, tmp_path, capsys, damage):
    cfg, path = gen_copy
    file, do, want = METADATA_DAMAGE[damage]
    do(path / file)
    for argv in (["dataset", "verify", str(path), "--no-progress"],
                 ["predictor", "evaluate", "--data", str(path), "--models", "prior",
                  "--out", str(tmp_path / "eval"), "--no-progress"],
                 ["predictor", "train", "--model", "lama", "--data", str(path),
                  "--out", str(tmp_path / "run"), "--no-progress"]):
        assert main(argv) == 2, argv
        line = _one_error_line(capsys)
        assert line.startswith(f"error: dataset store {path}") and want in line, line
    with pytest.raises(InputError, match="dataset store"):
        generate_dataset(cfg, path, workers=1, progress=False)


def test_a_store_without_metadata_checksums_is_read_with_a_warning(whole_store):
    _edit(whole_store / "zarr.json", lambda d: d["attributes"].pop(METADATA_CHECKSUMS))
    with pytest.warns(StoreWarning, match="has no metadata checksums"):
        ds = SnapshotStore.open(whole_store)
    assert ds.verify() == []
    # the schema is still checked: reversed levels are refused
    _edit(whole_store / "train/zarr.json", _set("levels", list(LEVELS[::-1])))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StoreWarning)
        with pytest.raises(DataError, match="strictly increasing"):
            SnapshotStore.open(whole_store)


def test_unfinished_maps_are_one_warning_line_in_evaluate(tmp_path, capsys):
    from tests.helpers.predictors import write_tiny_store

    path = write_tiny_store(tmp_path / "tiny.zarr")
    import zarr

    arr = zarr.open_array(str(path / "test" / "done"), mode="r+")
    flags = np.asarray(arr[:])
    flags[1] = False
    arr[:] = flags
    ds = SnapshotStore.open(path)
    with pytest.warns(StoreWarning, match=r"1 of 3 map\(s\) of split 'test' are unfinished"):
        assert ds.warn_unfinished("test") == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ds.warn_unfinished("train") == 0
    argv = ["predictor", "evaluate", "--data", str(path), "--models", "prior", "--out",
            str(tmp_path / "eval"), "--threads", "1", "--no-progress", "--levels", "0.5"]
    assert main(argv) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert err == [f"warning: dataset store {path}: 1 of 3 map(s) of split 'test' are unfinished "
                   "(an interrupted `dataset generate`) and left out; rerun it to finish the store"]


def test_unfinished_maps_are_one_warning_line_in_train(tmp_path, capsys):
    import zarr

    from tests.helpers.predictors import TINY_LAMA, write_tiny_store

    path = write_tiny_store(tmp_path / "tiny.zarr")
    arr = zarr.open_array(str(path / "train" / "done"), mode="r+")
    arr[4:6] = False
    opts = [x for k, v in TINY_LAMA.items() for x in ("--model-option", f"{k}={v}")]
    argv = ["predictor", "train", "--model", "lama", "--data", str(path), "--out",
            str(tmp_path / "run"), "--steps", "1", "--batch-size", "2", "--threads", "1",
            "--no-progress", "--warmup-steps", "0", *opts]
    assert main(argv) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("warning:")]
    assert err == [f"warning: dataset store {path}: 2 of 6 map(s) of split 'train' are unfinished "
                   "(an interrupted `dataset generate`) and left out; rerun it to finish the store"]


def test_small_store_writes_still_verify(tmp_path):
    path = tmp_path / "ds.zarr"
    with StoreWriter.open_or_create(path, [layout(n_maps=2)], ATTRS) as writer:
        writer.write_map("train", block(0))
    assert SnapshotStore.open(path).verify() == []
