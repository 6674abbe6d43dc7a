"""A tiny data set config: what the data engine's tests and the ``dataset`` command's tests
generate (a few 20 m x 20 m towns, in a couple of seconds)."""

from __future__ import annotations

from typing import Any

from genexplore.datagen.generate import DatasetConfig, SplitConfig
from genexplore.robot.lidar import LidarConfig
from genexplore.world.town import TownConfig

TINY_DATA_TOWN = TownConfig(size_m=(20.0, 20.0), n_buildings=(2, 4), building_width_m=(4.0, 7.0),
                            building_depth_m=(3.0, 6.0), arm_thickness_m=(1.5, 2.5))
"""A 20 m x 20 m town (40 x 40 cells) with two to four small buildings of thin arms."""


def tiny_dataset_config(seed: int = 1, n_train: int = 3, n_test: int = 2, **fields: Any) -> DatasetConfig:
    """``n_train`` training maps (2 rollouts, snapshots at 20 / 50 / 80 %) and ``n_test`` test
    maps (1 rollout, 35 / 65 %) of :data:`TINY_DATA_TOWN`, seen by a 5 m, 90-ray lidar;
    ``fields`` set other :class:`~genexplore.datagen.generate.DatasetConfig` fields."""
    return DatasetConfig(
        seed=seed,
        splits=(SplitConfig("train", n_train, 2, (0.2, 0.5, 0.8)),
                SplitConfig("test", n_test, 1, (0.35, 0.65))),
        town=TINY_DATA_TOWN, lidar=LidarConfig(range_m=5.0, n_rays=90), **fields)


def tiny_floorplan_config():
    """A floor plan of 12-19 m x 8-14 m (0.1 m cells), small enough for the 20 m tiny canvas."""
    from genexplore.world.floorplan import FloorPlanConfig

    return FloorPlanConfig(width_m=(12.0, 19.0), height_m=(8.0, 14.0))
