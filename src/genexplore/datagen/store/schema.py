"""The data set's format on disk: names, dtypes, chunking, checksums, and what a reader may rely on.

A data set holds, for every generated town map, the ground truth, the building labels and
the tri-state exploration snapshots taken while simulated robots explored it (paper,
"Training Set").  It is a chunked, compressed Zarr v3 store.

Schema (``format = "genexplore-dataset-v2"``; readers may rely on every name below)::

    root attrs: format        "genexplore-dataset-v2"
                town_version  version of the town generator that drew the maps
                config        resolved DatasetConfig as a dict (genexplore.core.config.to_dict)
                seed          the data set seed
                created_by    "genexplore <version>"
                metadata_checksums  {name: 16 hex digits}: checksums of every other root
                              attribute, split attribute and array metadata, written at
                              creation (:mod:`.files`; stores of older versions lack it)
    <split>/   (one group per split, e.g. "train", "test")
      group attrs: levels (list of coverage fractions), n_maps, n_rollouts, shape [H, W],
                   resolution_m, split_key (the integer that seeds the split's maps)
      truth      uint8   [n_maps, H, W]                   CellState FREE / OCCUPIED
      labels     int32   [n_maps, H, W]                   building instance ids (0 = none)
      snapshots  uint8   [n_maps, n_rollouts, n_levels, H, W]
                         CellState UNKNOWN / FREE / OCCUPIED; all UNKNOWN where not valid
      coverage   float32 [n_maps, n_rollouts, n_levels]   coverage when the snapshot was
                         taken (fraction of observable cells known); NaN where never reached
      time_s     float32 [n_maps, n_rollouts, n_levels]   simulated time of the snapshot; NaN
      valid      bool    [n_maps, n_rollouts, n_levels]   the level was reached in the rollout
      map_seed   uint64  [n_maps]    seed of the map: np.random.SeedSequence(map_seed) drives
                         its town and its rollouts (see generate.map_seed)
      snapshot_checksum uint64 [n_maps, n_rollouts, n_levels]  checksum of each snapshot
      checksum   uint64  [n_maps, 3] checksums of the map's truth, labels and record (its
                         coverage, time_s, valid, map_seed and snapshot_checksum rows)
      done       bool    [n_maps]    the map's whole block and its checksums are written (last)

Checksums.  A checksum (:func:`checksum`) is the 64-bit BLAKE2b digest of an array's decoded
bytes (C order), read as a little-endian integer; the record checksum
(:func:`record_checksum`) covers a map's small rows.  They exist because Zarr fills a missing
chunk with the fill value (zeros) without a word, and a damaged one ends in a codec error:
with them a reader can tell a whole map from a damaged one (:mod:`.reader`).  Format v1
stores (:data:`OLD_FORMATS`) have no checksums, so :func:`check_format` refuses them with the
advice to regenerate them.

Layout (:func:`array_specs`).  Every map owns fixed slots (index ``map`` along axis 0), so a
map is never stored twice.  ``truth``/``labels`` have one chunk per map; ``snapshots`` has one
chunk per snapshot ``(1, 1, 1, H, W)`` grouped into one shard (one file) per map, so a random
snapshot reads one small chunk without producing 180,000 files.  The small per-map arrays
(:data:`SMALL_ARRAYS`) are chunked by :data:`SMALL_CHUNK_MAPS` maps and every one of their
chunks is written when the store is created (:mod:`.writer`), so a chunk file missing later is
damage, not "not written yet".  Every array is compressed with Zstandard level
:data:`ZSTD_LEVEL`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from genexplore.core.config import check_int
from genexplore.core.errors import DataError, InputError

DATASET_FORMAT = "genexplore-dataset-v2"
OLD_FORMATS = ("genexplore-dataset-v1",)
"""Formats of older genexplore versions: refused with the advice to regenerate (no checksums)."""
SMALL_CHUNK_MAPS = 256
"""Maps per chunk of the small per-map arrays (:data:`SMALL_ARRAYS`)."""
SMALL_ARRAYS = ("coverage", "time_s", "valid", "map_seed", "snapshot_checksum", "checksum", "done")
"""The per-map arrays chunked by :data:`SMALL_CHUNK_MAPS` maps, written in full at creation."""
CHECKSUM_COLUMNS = ("truth", "labels", "record")
"""What the columns of the ``checksum`` array cover."""
ZSTD_LEVEL = 3
"""The Zstandard level of every array."""
FILL_VALUES: dict[str, Any] = {"coverage": np.nan, "time_s": np.nan, "valid": False, "map_seed": 0,
                               "snapshot_checksum": 0, "checksum": 0, "done": False}
"""The fill value of each small array: what a map's rows hold until the map is written."""


def checksum(*arrays: Any) -> int:
    """The 64-bit BLAKE2b digest of the arrays' bytes (C order), as an unsigned integer."""
    h = hashlib.blake2b(digest_size=8)
    for a in arrays:
        h.update(memoryview(np.ascontiguousarray(a)).cast("B"))
    return int.from_bytes(h.digest(), "little")


def record_checksum(coverage: np.ndarray, time_s: np.ndarray, valid: np.ndarray, seed: Any,
                    snapshot_checksums: np.ndarray) -> int:
    """Checksum of one map's small rows (the third column of ``checksum``)."""
    return checksum(np.asarray(coverage, np.float32), np.asarray(time_s, np.float32),
                    np.asarray(valid, bool), np.asarray(seed, np.uint64),
                    np.asarray(snapshot_checksums, np.uint64))


@dataclass(frozen=True)
class SplitLayout:
    """What the writer needs to lay out one split: its size, levels, map shape and seeds."""

    name: str
    n_maps: int
    n_rollouts: int
    levels: tuple[float, ...]
    shape: tuple[int, int]
    resolution_m: float
    split_key: int
    map_seeds: np.ndarray  # uint64 [n_maps]

    def __post_init__(self) -> None:
        check_int(f"split {self.name!r}: n_maps", self.n_maps, 1)
        check_int(f"split {self.name!r}: n_rollouts", self.n_rollouts, 1)
        seeds = np.asarray(self.map_seeds, dtype=np.uint64)
        if seeds.shape != (self.n_maps,):
            raise InputError(
                f"split {self.name!r}: map_seeds has shape {seeds.shape}, expected ({self.n_maps},)"
            )
        object.__setattr__(self, "map_seeds", seeds)

    def attrs(self) -> dict[str, Any]:
        return {
            "levels": [float(v) for v in self.levels],
            "n_maps": int(self.n_maps),
            "n_rollouts": int(self.n_rollouts),
            "shape": [int(v) for v in self.shape],
            "resolution_m": float(self.resolution_m),
            "split_key": int(self.split_key),
        }


@dataclass
class MapBlock:
    """Everything stored for one map of one split (what a worker returns to the writer)."""

    map_index: int
    truth: np.ndarray  # uint8 [H, W]
    labels: np.ndarray  # int32 [H, W]
    snapshots: np.ndarray  # uint8 [R, L, H, W]
    coverage: np.ndarray  # float32 [R, L]
    time_s: np.ndarray  # float32 [R, L]
    valid: np.ndarray  # bool [R, L]

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())


@dataclass(frozen=True)
class ArraySpec:
    """One array of a split: its shape, dtype, chunk shape, fill value and shard shape (None:
    not sharded)."""

    shape: tuple[int, ...]
    dtype: str
    chunks: tuple[int, ...]
    fill_value: Any
    shards: tuple[int, ...] | None = None


def array_specs(layout: SplitLayout) -> dict[str, ArraySpec]:
    """The arrays of one split (module docstring, "Layout"): ``truth``, ``labels``,
    ``snapshots``, then the :data:`SMALL_ARRAYS`."""
    n, r, lv = layout.n_maps, layout.n_rollouts, len(layout.levels)
    h, w = layout.shape
    specs = {
        "truth": ArraySpec((n, h, w), "uint8", (1, h, w), 0),
        "labels": ArraySpec((n, h, w), "int32", (1, h, w), 0),
        "snapshots": ArraySpec((n, r, lv, h, w), "uint8", (1, 1, 1, h, w), 0,
                               shards=(1, r, lv, h, w)),
    }
    shapes = {"coverage": ((n, r, lv), "float32"), "time_s": ((n, r, lv), "float32"),
              "valid": ((n, r, lv), "bool"), "map_seed": ((n,), "uint64"),
              "snapshot_checksum": ((n, r, lv), "uint64"),
              "checksum": ((n, len(CHECKSUM_COLUMNS)), "uint64"), "done": ((n,), "bool")}
    small = min(n, SMALL_CHUNK_MAPS)
    for name in SMALL_ARRAYS:
        shape, dtype = shapes[name]
        specs[name] = ArraySpec(shape, dtype, (small, *shape[1:]), FILL_VALUES[name])
    return specs


def compressor():
    """The codec of every array (Zstandard, :data:`ZSTD_LEVEL`)."""
    from zarr.codecs import ZstdCodec

    return ZstdCodec(level=ZSTD_LEVEL)


def check_format(path: str | Path, attrs: Mapping[str, Any]) -> None:
    """Refuse a store whose root ``format`` is not :data:`DATASET_FORMAT`: an old format with
    the advice to regenerate it (:class:`DataError`), anything else as not a data set of this
    version (:class:`InputError`)."""
    fmt = attrs.get("format")
    if fmt in OLD_FORMATS:
        raise DataError(
            f"dataset store {path} has the old format {fmt!r} (no checksums, so damage "
            f"cannot be detected); regenerate it into a new folder (`genexplore dataset generate`)"
        )
    if fmt != DATASET_FORMAT:
        raise InputError(
            f"{path} has format {fmt!r}; this version of genexplore reads {DATASET_FORMAT!r}"
        )
