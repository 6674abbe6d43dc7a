"""Fixtures of the store tests: a partly written store and copies of a whole one."""

from __future__ import annotations

import shutil

import pytest

from genexplore.datagen.store import StoreWriter
from tests.helpers.store import ATTRS, WHOLE_MAPS, block, layout


@pytest.fixture
def store(tmp_path):
    """Train maps 0, 2 and 3 of 4 written (map 1 never), test map 1 of 2 (one rollout)."""
    path = tmp_path / "ds.zarr"
    with StoreWriter.open_or_create(path, [layout(), layout("test", 2, 1)], ATTRS) as writer:
        for m in (0, 2, 3):
            writer.write_map("train", block(m))
        writer.write_map("test", block(1, n_rollouts=1))
    return path


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    path = tmp_path_factory.mktemp("pristine") / "ds.zarr"
    with StoreWriter.open_or_create(path, [layout(n_maps=WHOLE_MAPS)], ATTRS) as writer:
        for m in range(WHOLE_MAPS):
            writer.write_map("train", block(m, every_level=True))
    return path


@pytest.fixture
def whole_store(pristine, tmp_path):
    """A fresh copy of a store whose ``WHOLE_MAPS`` train maps are all written (to damage)."""
    path = tmp_path / "ds.zarr"
    shutil.copytree(pristine, path)
    return path
