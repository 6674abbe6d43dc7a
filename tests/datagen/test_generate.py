"""Data set generation: config, per-map determinism, worker independence, resume, Ray, GIF."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from genexplore.core.config import from_dict, to_dict
from genexplore.datagen.generate import (
    TEST_LEVELS,
    TRAIN_LEVELS,
    DatasetConfig,
    SplitConfig,
    generate_dataset,
    generate_map_block,
    map_seed,
    rollout_gif,
)
from genexplore.datagen.robots import BounceConfig
from genexplore.datagen.store import SnapshotStore
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, observable_mask
from tests.helpers.datasets import tiny_dataset_config as tiny_config


def _arrays(path):
    ds = SnapshotStore.open(path)
    import zarr

    root = zarr.open_group(str(path), mode="r")
    return {f"{s}/{name}": np.asarray(root[s][name][:]) for s in ds.splits
            for name in ("truth", "labels", "snapshots", "coverage", "time_s", "valid",
                         "map_seed", "done")}


def assert_same_arrays(a, b):
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


# -- config -----------------------------------------------------------------------------------
def test_paper_scale_counts():
    cfg = DatasetConfig.paper_scale()
    assert cfg.split("train").n_snapshots == 180_000 and cfg.split("train").n_maps == 2000
    assert cfg.split("test").n_snapshots == 30_000 and cfg.split("test").levels == TEST_LEVELS
    assert cfg.split("train").levels == TRAIN_LEVELS


def test_config_round_trips_through_a_dict():
    cfg = tiny_config()
    assert from_dict(DatasetConfig, to_dict(cfg)) == cfg


@pytest.mark.parametrize("kwargs, match", [
    (dict(n_maps=0), r"n_maps must be an integer in \[1, 1000000\]"),
    (dict(n_rollouts=-1), r"n_rollouts must be an integer in \[1, 10000\]"),
    (dict(levels=(0.5, 0.2)), "strictly increasing"),
    (dict(levels=(0.0, 0.5)), r"in \(0, 1\)"),
    (dict(levels=()), "must not be empty"),
    (dict(name="my split"), "identifier"),
])
def test_split_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SplitConfig(**kwargs)


def test_dataset_config_validation():
    with pytest.raises(ValueError, match="unique"):
        DatasetConfig(splits=(SplitConfig("a"), SplitConfig("a")))
    with pytest.raises(ValueError, match="seed must be"):
        DatasetConfig(seed=-1)
    with pytest.raises(ValueError, match="at least one"):
        DatasetConfig(splits=())


def test_map_seeds_differ_by_split_and_map_and_are_stable():
    assert map_seed(0, "train", 3) == map_seed(0, "train", 3)
    seeds = {map_seed(0, s, i) for s in ("train", "test") for i in range(50)}
    assert len(seeds) == 100
    assert map_seed(1, "train", 0) != map_seed(0, "train", 0)


# -- one map ----------------------------------------------------------------------------------
def test_map_block_is_deterministic_and_consistent_with_its_truth():
    cfg = tiny_config()
    a = generate_map_block(cfg, "train", 1)
    b = generate_map_block(cfg, "train", 1)
    for f in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))
    assert a.snapshots.shape == (2, 3, 40, 40) and a.valid.all()
    observable = observable_mask(a.truth)
    for r in range(2):
        prev = -1.0
        for j, level in enumerate((0.2, 0.5, 0.8)):
            snap = a.snapshots[r, j]
            known = snap != UNKNOWN
            np.testing.assert_array_equal(snap[known], a.truth[known])  # perfect sensing
            cov = (known & observable).sum() / observable.sum()
            assert a.coverage[r, j] == pytest.approx(cov, abs=1e-6)
            assert a.coverage[r, j] >= level and a.coverage[r, j] >= prev
            prev = a.coverage[r, j]
    assert set(np.unique(a.truth)) <= {int(FREE), int(OCCUPIED)}
    np.testing.assert_array_equal(a.labels > 0, a.truth == OCCUPIED)
    other = generate_map_block(cfg, "train", 2)
    assert not np.array_equal(other.truth, a.truth)


def test_levels_not_reached_are_invalid_and_nan():
    cfg = tiny_config(bounce=BounceConfig(max_time_s=3.0))
    block = generate_map_block(cfg, "train", 0)
    assert not block.valid.all()
    assert np.isnan(block.coverage[~block.valid]).all()
    assert np.isnan(block.time_s[~block.valid]).all()
    assert (block.snapshots[~block.valid] == UNKNOWN).all()


# -- whole data sets --------------------------------------------------------------------------
def test_generate_writes_every_split_and_resumes_after_a_crash(tmp_path):
    cfg = tiny_config()
    full = tmp_path / "full.zarr"
    res = generate_dataset(cfg, full, workers=1, progress=False)
    assert res.maps_written == 5 and res.maps_skipped == 0
    ds = SnapshotStore.open(full)
    assert ds.done("train").all() and ds.done("test").all()
    assert len(ds.index("train")) == 3 * 2 * 3 and len(ds.index("test")) == 2 * 1 * 2
    # a towns-only store records its config without the floor-plan fields, as before they existed
    assert from_dict(DatasetConfig, ds.attrs["config"]) == cfg and ds.attrs["seed"] == 1
    assert ds.attrs["config"] == {k: v for k, v in to_dict(cfg).items() if not k.startswith("floorplan")}
    assert ds.map_seeds("test")[1] == map_seed(1, "test", 1)

    crashed = tmp_path / "crashed.zarr"

    def crash_after_two(split, map_index, seen=[]):
        seen.append((split, map_index))
        if len(seen) == 2:
            raise KeyboardInterrupt("simulated crash")

    with pytest.raises(KeyboardInterrupt):
        generate_dataset(cfg, crashed, workers=1, progress=False, on_map_done=crash_after_two)
    assert SnapshotStore.open(crashed).done("train").sum() == 2
    again = generate_dataset(cfg, crashed, workers=1, progress=False)
    assert again.maps_skipped == 2 and again.maps_written == 3
    assert_same_arrays(_arrays(full), _arrays(crashed))
    nothing = generate_dataset(cfg, crashed, workers=1, progress=False)
    assert nothing.maps_written == 0 and nothing.maps_skipped == 5


def test_workers_do_not_change_the_data(tmp_path):
    cfg = tiny_config(seed=5, n_train=4, n_test=1)
    generate_dataset(cfg, tmp_path / "one.zarr", workers=1, progress=False)
    generate_dataset(cfg, tmp_path / "two.zarr", workers=2, progress=False)
    assert_same_arrays(_arrays(tmp_path / "one.zarr"), _arrays(tmp_path / "two.zarr"))


def test_rerun_with_another_config_is_refused(tmp_path):
    out = tmp_path / "ds.zarr"
    generate_dataset(tiny_config(n_train=1, n_test=1), out, workers=1, progress=False)
    with pytest.raises(ValueError, match=r"different config \(config.seed: stored"):
        generate_dataset(tiny_config(seed=2, n_train=1, n_test=1), out, workers=1,
                         progress=False)
    with pytest.raises(ValueError, match="n_maps"):
        generate_dataset(tiny_config(n_train=2, n_test=1), out, workers=1, progress=False)


def test_bad_backend_options(tmp_path):
    with pytest.raises(ValueError, match="unknown backend 'dask'"):
        generate_dataset(tiny_config(), tmp_path / "x.zarr", backend="dask")
    with pytest.raises(ValueError, match="a Ray address needs the backend 'ray'"):
        generate_dataset(tiny_config(), tmp_path / "x.zarr", ray_address="auto")
    with pytest.raises(ValueError, match=r"workers must be an integer in \[1, inf\]"):
        generate_dataset(tiny_config(), tmp_path / "x.zarr", workers=0)
    assert not (tmp_path / "x.zarr").exists()


@pytest.mark.slow
def test_ray_backend_gives_the_same_data(tmp_path):
    try:
        import ray
    except ImportError:
        pytest.skip("ray is not installed")
    cfg = tiny_config(seed=3, n_train=2, n_test=1)
    generate_dataset(cfg, tmp_path / "local.zarr", workers=1, progress=False)
    assert not ray.is_initialized()
    # no address: generate_dataset starts a local Ray with num_cpus=workers, shuts it down
    res = generate_dataset(cfg, tmp_path / "ray.zarr", backend="ray", workers=2,
                           progress=False)
    assert not ray.is_initialized()
    assert res.maps_written == 3
    assert_same_arrays(_arrays(tmp_path / "local.zarr"), _arrays(tmp_path / "ray.zarr"))


# -- GIF --------------------------------------------------------------------------------------
def test_rollout_gif(tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "roll.gif"
    rollout_gif(tiny_config(), 4, out, levels=(0.3, 0.6), frame_every=5, scale=2)
    frames = iio.imread(out)
    assert frames.ndim == 4 and frames.shape[0] > 1 and frames.shape[1:3] == (80, 80)
    gray = (frames[..., 0] == 128) & (frames[..., 1] == 128)
    assert gray[0].mean() > gray[-1].mean()  # unknown shrinks as the robots explore
    with pytest.raises(ValueError, match="end in .gif"):
        rollout_gif(tiny_config(), 4, tmp_path / "roll.png")
    assert not (tmp_path / "roll.png").exists()


# -- floor plans --------------------------------------------------------------------------------
def _plans_config(fraction=1.0, **fields):
    from tests.helpers.datasets import tiny_floorplan_config

    return tiny_config(floorplan_fraction=fraction, floorplan=tiny_floorplan_config(), **fields)


def test_towns_only_data_is_unchanged_by_the_floorplan_fields():
    from genexplore.datagen.generate import is_floorplan_map, store_attrs

    towns = tiny_config()
    assert not any(is_floorplan_map(towns, "train", i) for i in range(3))
    # a zero share draws nothing, so the block is the same whatever the plan config says
    other = dataclasses.replace(towns, floorplan=_plans_config().floorplan)
    a, b = generate_map_block(towns, "train", 0), generate_map_block(other, "train", 0)
    np.testing.assert_array_equal(a.snapshots, b.snapshots)
    attrs = store_attrs(towns)
    assert "floorplan_version" not in attrs and "floorplan" not in attrs["config"]
    assert store_attrs(_plans_config())["floorplan_version"] == "floorplan-v1"


def test_floorplan_block_sits_on_the_canvas_with_known_free_padding():
    cfg = _plans_config()
    block = generate_map_block(cfg, "train", 0)
    truth = block.truth
    assert truth.shape == cfg.town.shape
    occ_rows = np.flatnonzero((truth == OCCUPIED).any(axis=1))
    occ_cols = np.flatnonzero((truth == OCCUPIED).any(axis=0))
    h, w = occ_rows.max() + 1, occ_cols.max() + 1
    assert occ_rows.min() == 0 and occ_cols.min() == 0  # the plan starts in the first row/column
    assert h < truth.shape[0] or w < truth.shape[1]
    pad = np.ones(truth.shape, dtype=bool)
    pad[:h, :w] = False
    assert (truth[pad] == FREE).all() and (block.snapshots[:, :, pad] == FREE).all()
    # the plan's outer wall is closed: its first and last rows and columns are wall
    assert (truth[0, :w] == OCCUPIED).all() and (truth[:h, w - 1] == OCCUPIED).all()
    # every requested level is reached by the waypoint walk, and coverage grows
    assert block.valid.all()
    assert (np.diff(block.coverage, axis=1) >= 0).all()
    # a snapshot never knows a cell wrongly
    for snap in block.snapshots.reshape(-1, *truth.shape):
        known = (snap != UNKNOWN) & ~pad
        np.testing.assert_array_equal(snap[known], truth[known])


def test_floorplan_share_mixes_kinds_per_map_deterministically():
    from genexplore.datagen.generate import is_floorplan_map

    cfg = _plans_config(0.5, seed=3)
    kinds = [is_floorplan_map(cfg, "train", i) for i in range(40)]
    assert 10 <= sum(kinds) <= 30
    assert kinds == [is_floorplan_map(cfg, "train", i) for i in range(40)]
    i_plan, i_town = kinds.index(True), kinds.index(False)
    plan_block = generate_map_block(cfg, "train", i_plan)
    town_block = generate_map_block(cfg, "train", i_town)
    # a plan's pad is known free in every snapshot; a town has unknown cells on its edge
    assert (plan_block.snapshots[..., -1, :] == FREE).all()
    assert (town_block.snapshots[0, 0, -1, :] == UNKNOWN).any()
    np.testing.assert_array_equal(generate_map_block(cfg, "train", i_plan).snapshots, plan_block.snapshots)


def test_floorplan_config_must_fit_the_canvas():
    from genexplore.core.errors import InputError
    from genexplore.world.floorplan import FloorPlanConfig

    with pytest.raises(InputError, match="must fit the store's canvas of 20 x 20 m"):
        tiny_config(floorplan_fraction=0.5, floorplan=FloorPlanConfig())
    with pytest.raises(InputError, match="floorplan_fraction"):
        tiny_config(floorplan_fraction=1.5)
    with pytest.raises(InputError, match="by a whole factor"):
        tiny_config(floorplan_fraction=1.0,
                    floorplan=FloorPlanConfig(width_m=(12.0, 19.0), height_m=(8.0, 14.0), resolution_m=0.15))
    # a towns-only config does not care whether a plan would fit
    assert tiny_config(floorplan=FloorPlanConfig()).floorplan_fraction == 0.0


def test_floorplan_store_round_trips_and_resumes(tmp_path):
    cfg = _plans_config(0.5)
    out = tmp_path / "mix.zarr"
    generate_dataset(cfg, out, workers=1, progress=False)
    store = SnapshotStore.open(out)
    assert from_dict(DatasetConfig, store.attrs["config"]) == cfg
    again = generate_dataset(cfg, out, workers=1, progress=False)
    assert again.maps_written == 0
