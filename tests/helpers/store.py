"""Tiny hand-made data set stores for the store's own tests: layouts, map blocks, damage.

The blocks are random 12 x 10 maps (not towns), so a store of a few maps writes in
milliseconds; each block depends only on its map index (and ``seed``), so a test can compare
what it reads with ``block(m)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from genexplore.datagen.store import MapBlock, SplitLayout

H, W = 12, 10
LEVELS = (0.2, 0.5, 0.8)
ATTRS = {"town_version": "town-test", "config": {"seed": 3, "n": [1, 2]}, "seed": 3,
         "created_by": "test"}
"""The root attributes every test store is written with."""
WHOLE_MAPS = 3
"""Maps of the whole store of the store tests (every one written, every level reached)."""


def layout(name: str = "train", n_maps: int = 4, n_rollouts: int = 2) -> SplitLayout:
    return SplitLayout(name=name, n_maps=n_maps, n_rollouts=n_rollouts, levels=LEVELS,
                       shape=(H, W), resolution_m=0.5, split_key=7,
                       map_seeds=np.arange(100, 100 + n_maps, dtype=np.uint64))


def block(m: int, n_rollouts: int = 2, *, seed: int = 0, every_level: bool = False) -> MapBlock:
    """Map ``m``'s block: random truth and snapshots; unless ``every_level``, the last rollout
    never reached the last level (its snapshot all UNKNOWN, its coverage and time NaN)."""
    rng = np.random.default_rng([seed, m])
    truth = rng.integers(1, 3, (H, W)).astype(np.uint8)
    snaps = rng.integers(0, 3, (n_rollouts, len(LEVELS), H, W)).astype(np.uint8)
    valid = np.ones((n_rollouts, len(LEVELS)), dtype=bool)
    if not every_level:
        valid[-1, -1] = False
    snaps[~valid] = 0
    cov = np.where(valid, np.array(LEVELS) + 0.01, np.nan).astype(np.float32)
    return MapBlock(map_index=m, truth=truth, labels=(truth == 2).astype(np.int32) * (m + 1),
                    snapshots=snaps, coverage=cov, time_s=np.where(valid, 1.0, np.nan),
                    valid=valid)


# -- damage done to one file of a store -------------------------------------------------------
def delete(path: Path) -> None:
    path.unlink()


def truncate(path: Path) -> None:
    with path.open("r+b") as f:
        f.truncate(path.stat().st_size // 2)


def zero(path: Path) -> None:
    path.write_bytes(b"\0" * path.stat().st_size)
