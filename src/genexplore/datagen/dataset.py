"""The snapshot data set on disk: a chunked, compressed Zarr v3 store, its writer and its reader.

A data set holds, for every generated town map, the ground truth, the building labels and
the tri-state exploration snapshots taken while simulated robots explored it (paper,
"Training Set").  Training and evaluation read it through :class:`SnapshotStore`; the
generator (:mod:`genexplore.datagen.generate`) writes it through :class:`StoreWriter`.

Schema (``format = "genexplore-dataset-v1"``; readers may rely on every name below)::

    root attrs: format        "genexplore-dataset-v1"
                town_version  version of the town generator that drew the maps
                config        resolved DatasetConfig as a dict (genexplore.config.to_dict)
                seed          the data set seed
                created_by    "genexplore <version>"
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
      done       bool    [n_maps]    the map's whole block is written (set last)

Layout and crash safety.  Every map owns fixed slots (index ``map`` along axis 0), so a map
is never stored twice.  ``truth``/``labels`` have one chunk per map; ``snapshots`` has one
chunk per snapshot ``(1, 1, 1, H, W)`` grouped into one shard (one file) per map, so a random
snapshot reads one small chunk without producing 180,000 files.  The small per-map arrays are
chunked by :data:`SMALL_CHUNK_MAPS` maps.  Zarr's local store writes each file to a temporary
name and renames it into place, so a file is always either its old or its new version.  The
single writer stores a map's truth, labels, snapshots, coverage, time and validity and only
then sets ``done``; a run killed at any moment leaves some maps without ``done``, and a
restart rewrites exactly those (generation is deterministic, so rewriting is idempotent).
Leftover ``*.partial`` temporary files from a killed write are removed when a writer opens
the store.  The store skeleton itself is created in a temporary directory and renamed into
place, so a half-created store never exists.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from genexplore.errors import InputError

DATASET_FORMAT = "genexplore-dataset-v1"
SMALL_CHUNK_MAPS = 256
"""Maps per chunk of the small per-map arrays (coverage, time_s, valid, map_seed, done)."""

_ZSTD_LEVEL = 3
_WHOLE_SHARD_FRACTION = 4
"""``read`` fetches a map's whole shard when it needs at least 1/4 of the map's snapshots."""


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


def _compressor():
    from zarr.codecs import ZstdCodec

    return ZstdCodec(level=_ZSTD_LEVEL)


def _create_split(root, layout: SplitLayout) -> None:
    n, r, lv = layout.n_maps, layout.n_rollouts, len(layout.levels)
    h, w = layout.shape
    small = min(n, SMALL_CHUNK_MAPS)
    grp = root.create_group(layout.name, attributes=layout.attrs())
    comp = _compressor()
    full = {"write_empty_chunks": True}
    grp.create_array("truth", shape=(n, h, w), dtype="uint8", chunks=(1, h, w),
                     compressors=comp, fill_value=0, config=full)
    grp.create_array("labels", shape=(n, h, w), dtype="int32", chunks=(1, h, w),
                     compressors=comp, fill_value=0, config=full)
    grp.create_array("snapshots", shape=(n, r, lv, h, w), dtype="uint8",
                     chunks=(1, 1, 1, h, w), shards=(1, r, lv, h, w),
                     compressors=comp, fill_value=0, config=full)
    for name in ("coverage", "time_s"):
        grp.create_array(name, shape=(n, r, lv), dtype="float32", chunks=(small, r, lv),
                         compressors=comp, fill_value=np.nan)
    grp.create_array("valid", shape=(n, r, lv), dtype="bool", chunks=(small, r, lv),
                     compressors=comp, fill_value=False)
    seeds = grp.create_array("map_seed", shape=(n,), dtype="uint64", chunks=(small,),
                             compressors=comp, fill_value=0)
    seeds[:] = layout.map_seeds
    grp.create_array("done", shape=(n,), dtype="bool", chunks=(small,), compressors=comp,
                     fill_value=False)


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value))


def _differences(stored: Any, wanted: Any, prefix: str = "") -> list[str]:
    """Dotted paths where two JSON-like values differ (for a readable refusal message)."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        out: list[str] = []
        for key in sorted(set(stored) | set(wanted)):
            path = f"{prefix}.{key}" if prefix else str(key)
            if key not in stored or key not in wanted:
                out.append(path)
            else:
                out.extend(_differences(stored[key], wanted[key], path))
        return out
    if isinstance(stored, list) and isinstance(wanted, list) and len(stored) == len(wanted):
        out = []
        for i, (a, b) in enumerate(zip(stored, wanted)):
            out.extend(_differences(a, b, f"{prefix}[{i}]"))
        return out
    return [] if stored == wanted else [prefix or "<root>"]


class StoreWriter:
    """The single writer of a data set store: creates it (atomically) or resumes it.

    Only one writer may have a store open at a time (the generator's parent process).
    """

    def __init__(self, path: Path, group) -> None:
        self.path = path
        self._root = group
        self._arrays: dict[str, dict[str, Any]] = {}

    @classmethod
    def open_or_create(
        cls, path: str | Path, splits: Sequence[SplitLayout], attrs: dict[str, Any]
    ) -> "StoreWriter":
        """Open the store at ``path`` for writing, creating it if it does not exist.

        ``attrs`` are the root attributes (``format`` is added); an existing store is
        accepted only if its ``format``, ``town_version`` and ``config`` equal these, so a
        rerun with another seed or config is refused instead of mixing two data sets.
        """
        import zarr

        path = Path(path)
        attrs = _jsonable({**attrs, "format": DATASET_FORMAT})
        if path.exists():
            reader = SnapshotStore.open(path)  # validates the format
            for key in ("town_version", "config"):
                diff = _differences(reader.attrs.get(key), attrs.get(key))
                if diff:
                    where = ", ".join(f"{key}.{d}" if key == "config" else d for d in diff[:6])
                    raise InputError(
                        f"dataset store {path} was made with a different {key} "
                        f"(differs in {where}); rerun with the same options to resume, or "
                        "choose another --out"
                    )
            _remove_partial_files(path)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            for stale in path.parent.glob(f".{path.name}.creating-*"):
                shutil.rmtree(stale, ignore_errors=True)
            tmp = path.parent / f".{path.name}.creating-{uuid.uuid4().hex}"
            try:
                root = zarr.open_group(str(tmp), mode="w", attributes=attrs)
                for layout in splits:
                    _create_split(root, layout)
                os.rename(tmp, path)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        return cls(path, zarr.open_group(str(path), mode="r+"))

    def _split(self, split: str) -> dict[str, Any]:
        if split not in self._arrays:
            grp = self._root[split]
            self._arrays[split] = {name: grp[name] for name in (
                "truth", "labels", "snapshots", "coverage", "time_s", "valid", "done")}
        return self._arrays[split]

    def done(self, split: str) -> np.ndarray:
        return np.asarray(self._split(split)["done"][:], dtype=bool)

    def write_map(self, split: str, block: MapBlock) -> None:
        """Store one map's block, then mark it done (the order is what makes resume safe)."""
        arrays = self._split(split)
        m = int(block.map_index)
        snaps = arrays["snapshots"]
        expected = snaps.shape[1:]
        if block.snapshots.shape != expected:
            raise InputError(
                f"map {split}/{m}: snapshots shape {block.snapshots.shape}, expected {expected}"
            )
        arrays["truth"][m] = block.truth.astype(np.uint8, copy=False)
        arrays["labels"][m] = block.labels.astype(np.int32, copy=False)
        snaps[m] = block.snapshots.astype(np.uint8, copy=False)
        arrays["coverage"][m] = block.coverage.astype(np.float32, copy=False)
        arrays["time_s"][m] = block.time_s.astype(np.float32, copy=False)
        arrays["valid"][m] = block.valid.astype(bool, copy=False)
        arrays["done"][m] = True


def _remove_partial_files(path: Path) -> None:
    """Delete temporary files a killed zarr write left behind (they are never read)."""
    for dirpath, _dirs, files in os.walk(path):
        for name in files:
            if name.endswith(".partial"):
                Path(dirpath, name).unlink(missing_ok=True)


class SnapshotStore:
    """A read-only view of a data set store (see the module docstring for the schema)."""

    def __init__(self, path: Path, group) -> None:
        self.path = path
        self._root = group
        self.attrs: dict[str, Any] = dict(group.attrs)
        self.splits: list[str] = sorted(
            name for name in group.group_keys() if "snapshots" in group[name]
        )

    @classmethod
    def open(cls, path: str | Path) -> "SnapshotStore":
        """Open a store for reading; clear errors when it is missing or not a data set."""
        import zarr

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"dataset store {path} does not exist")
        if not path.is_dir() or not (path / "zarr.json").is_file():
            raise InputError(f"{path} is not a genexplore dataset store (no zarr.json)")
        try:
            group = zarr.open_group(str(path), mode="r")
        except Exception as exc:  # zarr raises several types for a bad store
            raise InputError(f"{path} is not a readable zarr group: {exc}") from None
        fmt = group.attrs.get("format")
        if fmt != DATASET_FORMAT:
            raise InputError(
                f"{path} has format {fmt!r}; this version of genexplore reads {DATASET_FORMAT!r}"
            )
        return cls(path, group)

    # -- metadata ---------------------------------------------------------------------------
    def _group(self, split: str):
        if split not in self.splits:
            raise KeyError(
                f"split {split!r} is not in {self.path}; splits: {', '.join(self.splits)}"
            )
        return self._root[split]

    @property
    def config(self) -> dict[str, Any]:
        """The resolved generator config (a dict; ``DatasetConfig`` can be rebuilt from it)."""
        return self.attrs["config"]

    @property
    def town_version(self) -> str:
        return str(self.attrs.get("town_version"))

    def levels(self, split: str) -> np.ndarray:
        return np.asarray(self._group(split).attrs["levels"], dtype=float)

    def n_maps(self, split: str) -> int:
        return int(self._group(split).attrs["n_maps"])

    def n_rollouts(self, split: str) -> int:
        return int(self._group(split).attrs["n_rollouts"])

    def shape(self, split: str) -> tuple[int, int]:
        h, w = self._group(split).attrs["shape"]
        return int(h), int(w)

    def resolution_m(self, split: str) -> float:
        return float(self._group(split).attrs["resolution_m"])

    def done(self, split: str) -> np.ndarray:
        return np.asarray(self._group(split)["done"][:], dtype=bool)

    def valid(self, split: str) -> np.ndarray:
        return np.asarray(self._group(split)["valid"][:], dtype=bool)

    def coverage(self, split: str) -> np.ndarray:
        return np.asarray(self._group(split)["coverage"][:], dtype=np.float32)

    def time_s(self, split: str) -> np.ndarray:
        return np.asarray(self._group(split)["time_s"][:], dtype=np.float32)

    def map_seeds(self, split: str) -> np.ndarray:
        return np.asarray(self._group(split)["map_seed"][:], dtype=np.uint64)

    # -- data -------------------------------------------------------------------------------
    def _check_map(self, split: str, map_id: int) -> int:
        n = self.n_maps(split)
        if not 0 <= int(map_id) < n:
            raise InputError(f"map id {map_id} out of range for split {split!r} (0..{n - 1})")
        return int(map_id)

    def truth(self, split: str, map_id: int) -> np.ndarray:
        """Ground truth of one map, uint8 [H, W] (CellState FREE / OCCUPIED)."""
        m = self._check_map(split, map_id)
        return np.asarray(self._group(split)["truth"][m])

    def labels(self, split: str, map_id: int) -> np.ndarray:
        """Building instance ids of one map, int32 [H, W] (0 where no building)."""
        m = self._check_map(split, map_id)
        return np.asarray(self._group(split)["labels"][m])

    def index(
        self, split: str, *, levels: Sequence[float] | None = None, only_done: bool = True
    ) -> np.ndarray:
        """``[N, 3]`` int64 rows ``(map, rollout, level_idx)`` of the valid snapshots.

        ``levels`` keeps only those coverage levels (values as stored, e.g. ``0.5``); with
        ``only_done`` (default) maps whose block is not complete are left out.  Rows are
        sorted by map, rollout, level.
        """
        mask = self.valid(split)
        if levels is not None:
            stored = self.levels(split)
            keep = np.zeros(len(stored), dtype=bool)
            for lv in levels:
                hit = np.flatnonzero(np.isclose(stored, float(lv), atol=1e-9))
                if hit.size == 0:
                    raise InputError(
                        f"level {lv} is not stored in split {split!r}; levels: "
                        + ", ".join(f"{v:g}" for v in stored)
                    )
                keep[hit] = True
            mask &= keep[None, None, :]
        if only_done:
            mask &= self.done(split)[:, None, None]
        return np.argwhere(mask).astype(np.int64)

    def read(self, split: str, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Snapshots and their truths for rows ``(map, rollout, level_idx)`` of ``idx``.

        Returns ``(snapshots uint8 [B, H, W], truth uint8 [B, H, W])`` in the order of
        ``idx``; reads go map by map (each truth once; one chunk per snapshot, or the map's
        whole shard when many of its snapshots are asked for).
        """
        idx = np.asarray(idx)
        if idx.ndim != 2 or idx.shape[1] != 3 or not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"idx must be an integer array [B, 3] (map, rollout, level_idx), "
                             f"got {idx.dtype} {idx.shape}")
        grp = self._group(split)
        snaps = grp["snapshots"]
        n, r, lv, h, w = snaps.shape
        for col, (name, bound) in enumerate((("map", n), ("rollout", r), ("level_idx", lv))):
            bad = (idx[:, col] < 0) | (idx[:, col] >= bound)
            if bad.any():
                raise InputError(f"idx {name} {int(idx[bad, col][0])} out of range 0..{bound - 1}")
        out = np.empty((len(idx), h, w), dtype=np.uint8)
        truth = np.empty((len(idx), h, w), dtype=np.uint8)
        order = np.lexsort((idx[:, 2], idx[:, 1], idx[:, 0]))
        maps, starts = np.unique(idx[order, 0], return_index=True)
        for m, rows in zip(maps.tolist(), np.split(order, starts[1:])):
            # one read per snapshot chunk, or the map's whole shard when that is cheaper
            if len(rows) * _WHOLE_SHARD_FRACTION >= r * lv:
                block = np.asarray(snaps[m])
                out[rows] = block[idx[rows, 1], idx[rows, 2]]
            else:
                for i in rows:
                    out[i] = snaps[m, int(idx[i, 1]), int(idx[i, 2])]
            truth[rows] = np.asarray(grp["truth"][m])
        return out, truth

    # -- summary ----------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """Counts per split and coverage level, versions, done/total maps and size on disk."""
        out: dict[str, Any] = {
            "path": str(self.path),
            "format": self.attrs.get("format"),
            "town_version": self.attrs.get("town_version"),
            "created_by": self.attrs.get("created_by"),
            "seed": self.attrs.get("seed"),
            "size_bytes": _dir_size(self.path),
            "splits": {},
        }
        for split in self.splits:
            done = self.done(split)
            valid = self.valid(split) & done[:, None, None]
            cov = self.coverage(split)
            per_level = []
            for j, level in enumerate(self.levels(split)):
                c = cov[:, :, j][valid[:, :, j]]
                per_level.append({
                    "level": float(level),
                    "snapshots": int(valid[:, :, j].sum()),
                    "missing": int(done.sum() * self.n_rollouts(split) - valid[:, :, j].sum()),
                    "mean_coverage": float(c.mean()) if c.size else math.nan,
                })
            out["splits"][split] = {
                "n_maps": self.n_maps(split),
                "done_maps": int(done.sum()),
                "n_rollouts": self.n_rollouts(split),
                "shape": list(self.shape(split)),
                "snapshots": int(valid.sum()),
                "levels": per_level,
            }
        return out


def _dir_size(path: Path) -> int:
    total = 0
    for dirpath, _dirs, files in os.walk(path):
        for name in files:
            try:
                total += os.path.getsize(os.path.join(dirpath, name))
            except OSError:
                pass
    return total
