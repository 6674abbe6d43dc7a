"""Reading a data set store: :class:`SnapshotStore`, every read checked against its checksums.

Training and evaluation read a data set through :class:`SnapshotStore` (schema and checksums
in :mod:`.schema`).  Zarr fills a missing chunk with the fill value (zeros) without a word, and
a damaged one ends in a codec error, so neither may reach a caller: every read of a finished
map is checked against its checksums (hashing a snapshot costs about a tenth of decoding it).
A mismatch, a missing chunk or an undecodable chunk raises
:class:`~genexplore.core.errors.DataError` (:class:`StoreDamagedError`, one line) naming the
store, the map and the array.  :meth:`SnapshotStore.verify` (``genexplore dataset verify``)
checks a whole store and lists its :class:`Damage`; a resumed writer (:mod:`.writer`)
regenerates the maps that fail it.

Only maps whose ``done`` flag is set can be read.  ``done`` is read first, because the writer
sets it last: the rows of a map read as done were complete before the read began, even while
a writer is at work.  The small per-map arrays of a split are read and checked once, at its
first use, so a ``SnapshotStore`` does not see maps written after that; open a new one.
:meth:`SnapshotStore.read` reads map by map: one chunk per snapshot, or the map's whole shard
when at least a quarter of its snapshots are asked for.

Opening checks the store's metadata first (:func:`.files.read_metadata`: every ``zarr.json``
bounded, checked against the schema and against the metadata checksums), and zarr then reads
the store through :func:`.files.checked_store`, which refuses a chunk file that is not a
regular file or is larger than its chunk may be; such a chunk is damage of its map like any
other.  A store without metadata checksums (an older genexplore) is read with a
:class:`~.files.StoreWarning`.

Unfinished maps (those without ``done``) are never read; :meth:`SnapshotStore.warn_unfinished`
(called by evaluation and training) warns, one line, how many maps of the split are left out,
rather than refusing: a store being generated can be tried while its writer runs, and the
tables say how many snapshots each level had.
"""

from __future__ import annotations

import math
import os
import stat
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from genexplore.core.config import check_int
from genexplore.core.errors import DataError, InputError
from genexplore.datagen.store.files import (
    ChunkFileError,
    StoreMeta,
    StoreWarning,
    checked_store,
    read_metadata,
)
from genexplore.datagen.store.schema import (
    CHECKSUM_COLUMNS,
    FILL_VALUES,
    SMALL_ARRAYS,
    checksum,
    record_checksum,
)

_WHOLE_SHARD_FRACTION = 4
"""``read`` fetches a map's whole shard when it needs at least 1/4 of the map's snapshots."""
_DECODE_ERRORS = (RuntimeError, ValueError)
"""What zarr and its codecs raise for a damaged chunk: ``RuntimeError`` (Zstd: "invalid input
data"), ``ValueError`` (the shard index's CRC: "Stored and computed checksum do not match")."""
_ADVICE = "rerun `genexplore dataset generate` with the same options to regenerate it"


def _one_line(exc: BaseException) -> str:
    """The codec's message, first sentence only (the CRC error goes on with raw bytes)."""
    text = " ".join(str(exc).split()).split(". ")[0].rstrip(".")
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass(frozen=True)
class Damage:
    """One damaged part of a store: maps ``first..end-1`` of ``split``, the array, the problem."""

    split: str
    first: int
    end: int
    array: str
    problem: str

    def describe(self, path: str | Path) -> str:
        where = (f"map {self.split}/{self.first}" if self.end == self.first + 1
                 else f"maps {self.split}/{self.first}-{self.end - 1}")
        return f"dataset store {path}: {where}: {self.array} {self.problem}"


class StoreDamagedError(DataError):
    """A read met a damaged map (``.damage`` says where); the message is one line."""

    def __init__(self, path: str | Path, damage: Damage) -> None:
        self.damage = damage
        super().__init__(f"{damage.describe(path)}; {_ADVICE}")


@dataclass
class _Small:
    """The small per-map arrays of one split as read, and the damage found in them."""

    arrays: dict[str, np.ndarray]
    damage: list[Damage]


class SnapshotStore:
    """A read-only view of a data set store (schema in :mod:`.schema`).

    Every read of map data is checked against the map's checksums (module docstring).  The
    small per-map arrays of a split are read and checked once, at its first use; open a new
    ``SnapshotStore`` to see maps written since.
    """

    def __init__(self, path: Path, group, meta: StoreMeta) -> None:
        self.path = path
        self._root = group
        self._meta = meta
        self.attrs: dict[str, Any] = dict(meta.root_attrs)
        self.splits: list[str] = sorted(meta.layouts)
        self._small_cache: dict[str, _Small] = {}
        self._groups: dict[str, Any] = {}
        self._arrays: dict[tuple[str, str], Any] = {}

    @classmethod
    def open(cls, path: str | Path) -> "SnapshotStore":
        """Open a store for reading; clear errors when it is missing or not a data set."""
        import zarr

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"dataset store {path} does not exist")
        if not path.is_dir() or not (path / "zarr.json").is_file():
            raise InputError(f"{path} is not a genexplore dataset store (no zarr.json)")
        meta = read_metadata(path)  # every zarr.json checked before zarr reads one
        try:
            group = zarr.open_group(store=checked_store(path, meta.bounds, read_only=True), mode="r")
        except Exception as exc:  # zarr raises several types for a bad store
            raise InputError(f"{path} is not a readable zarr group: {_one_line(exc)}") from None
        if not meta.checksummed:
            warnings.warn(f"dataset store {path} has no metadata checksums (written by an older "
                          "genexplore), so edits of its attributes cannot be found; generate it "
                          "again to have them checked", StoreWarning, stacklevel=2)
        return cls(path, group, meta)

    # -- metadata ---------------------------------------------------------------------------
    def _group(self, split: str):
        if split not in self._groups:  # opened once: each open reads its metadata from disk
            if split not in self.splits:
                raise KeyError(
                    f"split {split!r} is not in {self.path}; splits: {', '.join(self.splits)}"
                )
            self._groups[split] = self._root[split]
        return self._groups[split]

    def _array(self, split: str, name: str):
        if (split, name) not in self._arrays:
            grp = self._group(split)
            if name not in grp:
                raise DataError(f"dataset store {self.path}: split {split!r} has no array "
                                f"{name!r} (a damaged store); regenerate it")
            self._arrays[split, name] = grp[name]
        return self._arrays[split, name]

    @property
    def config(self) -> dict[str, Any]:
        """The resolved generator config (a dict; ``DatasetConfig`` can be rebuilt from it)."""
        return self.attrs["config"]

    @property
    def town_version(self) -> str:
        return str(self.attrs.get("town_version"))

    def _layout(self, split: str):
        self._group(split)  # the split's KeyError
        return self._meta.layouts[split]

    def levels(self, split: str) -> np.ndarray:
        return np.asarray(self._layout(split).levels, dtype=float)

    def n_maps(self, split: str) -> int:
        return self._layout(split).n_maps

    def n_rollouts(self, split: str) -> int:
        return self._layout(split).n_rollouts

    def shape(self, split: str) -> tuple[int, int]:
        return self._layout(split).shape

    def resolution_m(self, split: str) -> float:
        return self._layout(split).resolution_m

    def warn_unfinished(self, split: str) -> int:
        """Warn (a :class:`~.files.StoreWarning`, one line) when maps of ``split`` are not
        finished; returns how many are not."""
        done = self.done(split)
        left = int((~done).sum())
        if left:
            warnings.warn(f"dataset store {self.path}: {left} of {done.size} map(s) of split "
                          f"{split!r} are unfinished (an interrupted `dataset generate`) and left "
                          "out; rerun it to finish the store", StoreWarning, stacklevel=2)
        return left

    def done(self, split: str) -> np.ndarray:
        return self._small_checked(split)["done"].copy()

    def valid(self, split: str) -> np.ndarray:
        return self._small_checked(split)["valid"].copy()

    def coverage(self, split: str) -> np.ndarray:
        return self._small_checked(split)["coverage"].copy()

    def time_s(self, split: str) -> np.ndarray:
        return self._small_checked(split)["time_s"].copy()

    def map_seeds(self, split: str) -> np.ndarray:
        return self._small_checked(split)["map_seed"].copy()

    # -- checks -----------------------------------------------------------------------------
    def _small(self, split: str) -> _Small:
        """Read the small arrays chunk by chunk: a missing or undecodable chunk becomes a
        :class:`Damage` of its maps (read as not done); then each done map's row is checked
        against its record checksum."""
        if split in self._small_cache:
            return self._small_cache[split]
        n = self.n_maps(split)
        arrays: dict[str, np.ndarray] = {}
        damage: list[Damage] = []
        bad = np.zeros(n, dtype=bool)
        # ``done`` first: the writer sets it last, so the rows of a map read as done were
        # complete before this read began, even while a writer is at work
        for name in ("done", *(a for a in SMALL_ARRAYS if a != "done")):
            arr = self._array(split, name)
            if arr.shape[0] != n:
                raise DataError(f"dataset store {self.path}: split {split!r}: {name} has "
                                f"{arr.shape[0]} rows for {n} maps (a damaged store); regenerate it")
            out = np.empty(arr.shape, arr.dtype)
            step = arr.chunks[0]
            for lo in range(0, n, step):
                hi = min(lo + step, n)
                key = arr.metadata.encode_chunk_key((lo // step,) + (0,) * (arr.ndim - 1))
                problem = _chunk_file_problem(self.path / split / name / key, key)
                if problem is None:
                    try:
                        out[lo:hi] = arr[lo:hi]
                    except ChunkFileError as exc:
                        problem = f"chunk {key}: {exc}"
                    except _DECODE_ERRORS as exc:
                        problem = f"chunk {key} cannot be decoded ({_one_line(exc)})"
                if problem is not None:
                    damage.append(Damage(split, lo, hi, name, problem))
                    out[lo:hi] = FILL_VALUES[name]
                    bad[lo:hi] = True
            arrays[name] = out
        done = arrays["done"]
        done &= ~bad
        for m in np.flatnonzero(done).tolist():
            want = record_checksum(arrays["coverage"][m], arrays["time_s"][m], arrays["valid"][m],
                                   arrays["map_seed"][m], arrays["snapshot_checksum"][m])
            if want != int(arrays["checksum"][m, 2]):
                damage.append(Damage(split, m, m + 1, "coverage/time_s/valid/map_seed",
                                     "rows do not match their checksum"))
                done[m] = False
        self._small_cache[split] = _Small(arrays, damage)
        return self._small_cache[split]

    def _small_checked(self, split: str) -> dict[str, np.ndarray]:
        small = self._small(split)
        if small.damage:
            raise StoreDamagedError(self.path, small.damage[0])
        return small.arrays

    def _finished_map(self, split: str, map_id: Any, strict: bool = True
                      ) -> tuple[int, dict[str, np.ndarray]]:
        """The map id and the split's small arrays; ``strict`` refuses a split with any
        damage (readers), else damaged maps just count as not finished (:meth:`verify`)."""
        n = self.n_maps(split)
        m = check_int(f"map id of split {split!r}", map_id, 0, n - 1)
        small = self._small_checked(split) if strict else self._small(split).arrays
        if not small["done"][m]:
            raise DataError(f"dataset store {self.path}: map {split}/{m} is not finished (an "
                            "interrupted `dataset generate`; rerun it to finish the store)")
        return m, small

    def _decode(self, split: str, m: int, name: str, selection: tuple) -> np.ndarray:
        arr = self._array(split, name)
        try:
            return np.asarray(arr[selection])
        except ChunkFileError as exc:
            raise StoreDamagedError(self.path, Damage(split, m, m + 1, name, str(exc))) from None
        except _DECODE_ERRORS as exc:
            raise StoreDamagedError(self.path, Damage(
                split, m, m + 1, name, f"cannot be decoded ({_one_line(exc)})")) from None

    def _mismatch(self, split: str, m: int, what: str) -> StoreDamagedError:
        return StoreDamagedError(self.path, Damage(
            split, m, m + 1, what, "does not match its checksum (a missing, zeroed or changed chunk)"))

    def _checked_map_array(self, split: str, map_id: Any, name: str, strict: bool = True
                           ) -> np.ndarray:
        m, small = self._finished_map(split, map_id, strict)
        value = self._decode(split, m, name, (m,))
        if checksum(value) != int(small["checksum"][m, CHECKSUM_COLUMNS.index(name)]):
            raise self._mismatch(split, m, name)
        return value

    def _checked_snapshot(self, split: str, m: int, r: int, lv: int, value: np.ndarray,
                          small: dict[str, np.ndarray]) -> None:
        if checksum(value) != int(small["snapshot_checksum"][m, r, lv]):
            raise self._mismatch(split, m, f"snapshots[rollout {r}, level {lv}]")

    # -- data -------------------------------------------------------------------------------
    def truth(self, split: str, map_id: int) -> np.ndarray:
        """Ground truth of one finished map, uint8 [H, W] (CellState FREE / OCCUPIED)."""
        return self._checked_map_array(split, map_id, "truth")

    def labels(self, split: str, map_id: int) -> np.ndarray:
        """Building instance ids of one finished map, int32 [H, W] (0 where no building)."""
        return self._checked_map_array(split, map_id, "labels")

    def map_snapshots(self, split: str, map_id: int) -> np.ndarray:
        """All snapshots of one finished map, uint8 [R, L, H, W] (one read of its shard)."""
        return self._map_snapshots(split, map_id)

    def _map_snapshots(self, split: str, map_id: int, strict: bool = True) -> np.ndarray:
        m, small = self._finished_map(split, map_id, strict)
        block = self._decode(split, m, "snapshots", (m,))
        for r in range(block.shape[0]):
            for lv in range(block.shape[1]):
                self._checked_snapshot(split, m, r, lv, block[r, lv], small)
        return block

    def verify_map(self, split: str, map_id: int, *, strict: bool = True) -> None:
        """Decode one finished map whole and check every checksum (raises DataError;
        ``strict=False`` ignores damage of the split's other maps)."""
        self._checked_map_array(split, map_id, "truth", strict)
        self._checked_map_array(split, map_id, "labels", strict)
        self._map_snapshots(split, map_id, strict)

    def verify(self, *, progress: bool = False) -> list[Damage]:
        """Every damaged part of the store (empty when it is whole): the small arrays' chunks
        and records of every split, then each finished map decoded and checked in full."""
        from tqdm.auto import tqdm

        found: list[Damage] = []
        todo: list[tuple[str, int]] = []
        for split in self.splits:
            small = self._small(split)
            found.extend(small.damage)
            todo.extend((split, int(m)) for m in np.flatnonzero(small.arrays["done"]))
        for split, m in tqdm(todo, unit="map", desc=f"verify {self.path.name}",
                             disable=not progress, dynamic_ncols=True):
            try:
                self.verify_map(split, m, strict=False)
            except StoreDamagedError as exc:
                found.append(exc.damage)
        return found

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
                        f"dataset store {self.path}: level {lv} is not stored in split {split!r}; levels: "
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
        whole shard when many of its snapshots are asked for), every one checked against its
        checksum.  Only finished maps can be read.
        """
        idx = np.asarray(idx)
        if idx.ndim != 2 or idx.shape[1] != 3 or not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"idx must be an integer array [B, 3] (map, rollout, level_idx), "
                             f"got {idx.dtype} {idx.shape}")
        snaps = self._array(split, "snapshots")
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
            truth[rows] = self.truth(split, m)
            # one read per snapshot chunk, or the map's whole shard when that is cheaper
            if len(rows) * _WHOLE_SHARD_FRACTION >= r * lv:
                block = self.map_snapshots(split, m)
                out[rows] = block[idx[rows, 1], idx[rows, 2]]
            else:
                _, small = self._finished_map(split, m)
                for i in rows:
                    ri, li = int(idx[i, 1]), int(idx[i, 2])
                    out[i] = self._decode(split, m, "snapshots", (m, ri, li))
                    self._checked_snapshot(split, m, ri, li, out[i], small)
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


def _chunk_file_problem(path: Path, key: str) -> str | None:
    """Why the small chunk file at ``path`` cannot be read (missing, or not a regular file:
    a symlink, a folder, a fifo), or None."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return f"chunk {key} is missing"
    if stat.S_ISREG(mode):
        return None
    kind = ("a symbolic link" if stat.S_ISLNK(mode) else "a folder" if stat.S_ISDIR(mode)
            else "a device, fifo or socket")
    return f"chunk file {key} is {kind}, not a regular file"


def _dir_size(path: Path) -> int:
    total = 0
    for dirpath, _dirs, files in os.walk(path):
        for name in files:
            try:
                total += os.path.getsize(os.path.join(dirpath, name))
            except OSError:
                pass
    return total
