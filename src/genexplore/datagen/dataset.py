"""The snapshot data set on disk: a chunked, compressed Zarr v3 store, its writer and its reader.

A data set holds, for every generated town map, the ground truth, the building labels and
the tri-state exploration snapshots taken while simulated robots explored it (paper,
"Training Set").  Training and evaluation read it through :class:`SnapshotStore`; the
generator (:mod:`genexplore.datagen.generate`) writes it through :class:`StoreWriter`.

Schema (``format = "genexplore-dataset-v2"``; readers may rely on every name below)::

    root attrs: format        "genexplore-dataset-v2"
                town_version  version of the town generator that drew the maps
                config        resolved DatasetConfig as a dict (genexplore.core.config.to_dict)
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
      snapshot_checksum uint64 [n_maps, n_rollouts, n_levels]  checksum of each snapshot
      checksum   uint64  [n_maps, 3] checksums of the map's truth, labels and record (its
                         coverage, time_s, valid, map_seed and snapshot_checksum rows)
      done       bool    [n_maps]    the map's whole block and its checksums are written (last)

Checksums.  A checksum is the 64-bit BLAKE2b digest of an array's decoded bytes (C order),
read as a little-endian integer.  Zarr fills a missing chunk with the fill value (zeros)
without a word, and a damaged one ends in a codec error, so neither may reach a caller: every
read of a finished map is checked against its checksums (hashing a snapshot costs about a
tenth of decoding it), and the small per-map arrays are written in full when the store is
created, so a chunk file missing later is damage, not "not written yet".  A mismatch, a missing
chunk or an undecodable chunk raises :class:`~genexplore.core.errors.DataError` naming the store,
the map and the array.  :meth:`SnapshotStore.verify` (``genexplore dataset verify``) checks a
whole store, and a resumed writer regenerates the maps that fail it.  Format v1 stores have no
checksums and are refused with the advice to regenerate them.

Layout and crash safety.  Every map owns fixed slots (index ``map`` along axis 0), so a map
is never stored twice.  ``truth``/``labels`` have one chunk per map; ``snapshots`` has one
chunk per snapshot ``(1, 1, 1, H, W)`` grouped into one shard (one file) per map, so a random
snapshot reads one small chunk without producing 180,000 files.  The small per-map arrays are
chunked by :data:`SMALL_CHUNK_MAPS` maps.  Zarr's local store writes each file to a temporary
name and renames it into place, so a file is always either its old or its new version.  The
single writer stores a map's truth, labels, snapshots, coverage, time, validity and checksums
and only then sets ``done`` (the small rows of up to :data:`FLUSH_MAPS` maps are buffered and
written together, ``done`` last, when the writer is opened with ``flush_maps``); a run killed at
any moment leaves some maps without ``done``,
and a restart rewrites exactly those (generation is deterministic, so rewriting is
idempotent).  The store skeleton itself is created in a temporary directory
(``.<name>.creating-*``) and renamed into place, so a half-created store never exists.

One writer at a time.  :meth:`StoreWriter.open_or_create` holds an OS file lock
(:func:`genexplore.core.fileio.exclusive_lock`) on ``.<name>.lock`` beside the store until the
writer is closed; a second writer is refused at once.  The lock dies with its process, so a
store left by a ``kill -9`` resumes without help.  Only the lock holder removes leftovers (the
``.creating-*`` folders and zarr's ``*.partial`` files of a killed run), so two runs can never
delete each other's files.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from genexplore.core.config import check_int, config_differences, resume_refused
from genexplore.core.errors import DataError, InputError
from genexplore.core.fileio import exclusive_lock

DATASET_FORMAT = "genexplore-dataset-v2"
OLD_FORMATS = ("genexplore-dataset-v1",)
"""Formats of older genexplore versions: refused with the advice to regenerate (no checksums)."""
SMALL_CHUNK_MAPS = 256
"""Maps per chunk of the small per-map arrays (:data:`SMALL_ARRAYS`)."""
SMALL_ARRAYS = ("coverage", "time_s", "valid", "map_seed", "snapshot_checksum", "checksum", "done")
"""The per-map arrays chunked by :data:`SMALL_CHUNK_MAPS` maps, written in full at creation."""
FLUSH_MAPS = 32
"""The data engine's writer buffers the small rows of up to this many maps and writes them
together (then their ``done`` flags): a run killed before a flush redoes at most these maps."""
CHECKSUM_COLUMNS = ("truth", "labels", "record")
"""What the columns of the ``checksum`` array cover."""

_ZSTD_LEVEL = 3
_WHOLE_SHARD_FRACTION = 4
"""``read`` fetches a map's whole shard when it needs at least 1/4 of the map's snapshots."""
_FILL: dict[str, Any] = {"coverage": np.nan, "time_s": np.nan, "valid": False, "map_seed": 0,
                         "snapshot_checksum": 0, "checksum": 0, "done": False}
_DECODE_ERRORS = (RuntimeError, ValueError)
"""What zarr and its codecs raise for a damaged chunk: ``RuntimeError`` (Zstd: "invalid input
data"), ``ValueError`` (the shard index's CRC: "Stored and computed checksum do not match")."""
_ADVICE = "rerun `genexplore dataset generate` with the same options to regenerate it"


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


def _compressor():
    from zarr.codecs import ZstdCodec

    return ZstdCodec(level=_ZSTD_LEVEL)


class _ShardEncoder:
    """Encodes one map's ``snapshots`` shard as zarr's sharding codec would, in one pass.

    Zarr encodes a shard chunk by chunk through its async codec pipeline, about 1 ms of
    Python per 40 kB chunk (85 ms of the writer's 140 ms per map at paper size), while
    compressing them takes about 10 ms.  For the layout :func:`_create_split` makes (inner
    codecs bytes + zstd, index bytes (little endian) + crc32c at the end) this writes the same
    bytes directly: the chunks' zstd frames in zarr's Morton order, then the ``(offset,
    length)`` index and its CRC-32C.  ``tests/datagen/test_dataset.py`` checks the files are
    byte for byte the ones zarr writes.  Any other layout (a store made by another version)
    gets ``None`` from :meth:`for_array`, and its maps are written through zarr.
    """

    def __init__(self, arr, level: int, checksum: bool) -> None:
        from numcodecs import Zstd
        from zarr.core.indexing import morton_order_iter

        self._arr = arr
        self._zstd = Zstd(level=level, checksum=checksum)
        self._per_shard = tuple(s // c for s, c in zip(arr.shards, arr.chunks))
        self._order = list(morton_order_iter(self._per_shard))

    @classmethod
    def for_array(cls, arr) -> "_ShardEncoder | None":
        from zarr.codecs import BytesCodec, Crc32cCodec, ShardingCodec, ZstdCodec
        from zarr.codecs.sharding import ShardingCodecIndexLocation

        codecs = arr.metadata.codecs
        if len(codecs) != 1 or not isinstance(codecs[0], ShardingCodec) or arr.dtype != np.uint8:
            return None
        shard = codecs[0]
        inner, index = shard.codecs, shard.index_codecs
        ok = (len(inner) == 2 and isinstance(inner[0], BytesCodec) and isinstance(inner[1], ZstdCodec)
              and len(index) == 2 and isinstance(index[0], BytesCodec)
              and index[0].endian is not None and index[0].endian.value == "little"
              and isinstance(index[1], Crc32cCodec)
              and shard.index_location == ShardingCodecIndexLocation.end
              and arr.shards is not None and arr.shards[0] == 1
              and tuple(arr.shards[1:]) == tuple(arr.shape[1:])
              and all(c == 1 for c in arr.chunks[:-2]) and tuple(arr.chunks[-2:]) == tuple(arr.shape[-2:])
              and arr.metadata.chunk_key_encoding.name == "default")
        return cls(arr, inner[1].level, inner[1].checksum) if ok else None

    def encode(self, snapshots: np.ndarray) -> bytes:
        """The shard file of one map's ``snapshots`` (``[R, L, H, W]`` uint8, C order)."""
        import google_crc32c

        index = np.empty(self._per_shard + (2,), dtype="<u8")
        parts: list[bytes] = []
        offset = 0
        for coords in self._order:
            frame = self._zstd.encode(snapshots[coords[1:-2]])
            index[coords] = (offset, len(frame))
            offset += len(frame)
            parts.append(frame)
        index_bytes = index.tobytes()
        parts.append(index_bytes)
        parts.append(np.uint32(google_crc32c.value(index_bytes)).astype("<u4").tobytes())
        return b"".join(parts)

    def write(self, map_index: int, snapshots: np.ndarray) -> None:
        """Store the shard of map ``map_index`` (through the array's store, as zarr would)."""
        from zarr.core.buffer import default_buffer_prototype
        from zarr.core.sync import sync

        key = self._arr.metadata.encode_chunk_key((int(map_index),) + (0,) * (self._arr.ndim - 1))
        data = default_buffer_prototype().buffer.from_bytes(self.encode(snapshots))
        sync((self._arr.store_path / key).set(data))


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
    shapes = {"coverage": ((n, r, lv), "float32"), "time_s": ((n, r, lv), "float32"),
              "valid": ((n, r, lv), "bool"), "map_seed": ((n,), "uint64"),
              "snapshot_checksum": ((n, r, lv), "uint64"),
              "checksum": ((n, len(CHECKSUM_COLUMNS)), "uint64"), "done": ((n,), "bool")}
    for name in SMALL_ARRAYS:
        shape, dtype = shapes[name]
        arr = grp.create_array(name, shape=shape, dtype=dtype, chunks=(small, *shape[1:]),
                               compressors=comp, fill_value=_FILL[name], config=full)
        # every chunk is written now, so a chunk file missing later is damage
        arr[:] = layout.map_seeds if name == "map_seed" else np.full(shape, _FILL[name], dtype)


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value))


def lock_file(path: str | Path) -> Path:
    """The lock file of the store at ``path``: ``.<name>.lock`` beside it (it exists before
    the store does, so it also guards the store's creation)."""
    path = Path(path)
    return path.parent / f".{path.name}.lock"


class StoreWriter:
    """The single writer of a data set store: creates it (atomically) or resumes it.

    It holds the store's lock (module docstring) from :meth:`open_or_create` until
    :meth:`close` (or the end of a ``with`` block).  ``repaired`` lists the damaged maps found
    when an existing store was opened; they are marked not done, so they are generated again.
    """

    def __init__(self, path: Path, group, lock: contextlib.ExitStack | None = None) -> None:
        self.flush_maps = 1
        self.path = path
        self._root = group
        self._arrays: dict[str, dict[str, Any]] = {}
        self._encoders: dict[str, _ShardEncoder | None] = {}
        self._seed_cache: dict[str, np.ndarray] = {}
        self._pending: dict[str, list[tuple[int, dict[str, np.ndarray]]]] = {}
        self._lock = lock
        self.repaired: list[Damage] = []

    def close(self) -> None:
        """Write the rows still buffered (:meth:`flush`), then release the store's lock (the
        writer can no longer be used).  The rows are written even when closing on an error:
        their maps' arrays are complete, so marking them done is right."""
        try:
            if self._lock is not None:
                self.flush()
        finally:
            if self._lock is not None:
                self._lock.close()
                self._lock = None

    def __enter__(self) -> "StoreWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @classmethod
    def open_or_create(
        cls, path: str | Path, splits: Sequence[SplitLayout], attrs: dict[str, Any], *,
        progress: bool = False, flush_maps: int = 1,
    ) -> "StoreWriter":
        """Lock the store at ``path`` and open it for writing, creating it if it does not exist.

        ``attrs`` are the root attributes (``format`` is added); an existing store is
        accepted only if its ``format``, ``town_version`` and ``config`` equal these, so a
        rerun with another seed or config is refused instead of mixing two data sets.  An
        existing store is verified (a progress bar with ``progress``) and its damaged maps
        are reset, to be generated again.  A store locked by another writer is refused with
        :class:`~genexplore.core.fileio.LockedError`.

        ``flush_maps``: the small rows (coverage, time, validity, checksums, ``done``) of this
        many maps are buffered and written together (:meth:`flush`, also at :meth:`close`),
        which saves the writer a read-modify-write of each small chunk per map; the data
        engine uses :data:`FLUSH_MAPS`.  The default 1 writes each map's rows at once, so a
        writer that is never closed still leaves every map it wrote done.
        """
        check_int("flush_maps", flush_maps, 1, SMALL_CHUNK_MAPS)
        path = Path(path)
        stack = contextlib.ExitStack()
        path.parent.mkdir(parents=True, exist_ok=True)
        stack.enter_context(exclusive_lock(lock_file(path), f"dataset store {path}"))
        try:
            writer = cls._open_locked(path, splits, attrs, progress)
        except BaseException:
            stack.close()
            raise
        writer._lock = stack
        writer.flush_maps = int(flush_maps)
        return writer

    @classmethod
    def _open_locked(cls, path: Path, splits: Sequence[SplitLayout], attrs: dict[str, Any],
                     progress: bool) -> "StoreWriter":
        import zarr

        attrs = _jsonable({**attrs, "format": DATASET_FORMAT})
        # leftovers of a killed run: only the lock holder gets here, so none is in use
        for stale in path.parent.glob(f".{path.name}.creating-*"):
            shutil.rmtree(stale, ignore_errors=True)
        if path.exists():
            reader = SnapshotStore.open(path)  # validates the format
            diff = config_differences({k: reader.attrs.get(k) for k in ("town_version", "config")},
                                      {k: attrs.get(k) for k in ("town_version", "config")})
            if diff:
                raise InputError(resume_refused(
                    f"dataset store {path}", diff,
                    "rerun with the same options to resume, or write to another store"))
            _remove_partial_files(path)
            damage = reader.verify(progress=progress)
            writer = cls(path, zarr.open_group(str(path), mode="r+"))
            writer._reset(damage, {s.name: s for s in splits})
            return writer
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

    def _reset(self, damage: Sequence[Damage], layouts: dict[str, SplitLayout]) -> None:
        """Mark damaged maps not done, then delete their chunks (so rewriting them never has to
        decode a damaged file); a damaged small chunk is written afresh, ``done`` first."""
        for d in damage:
            small_chunk = d.array in SMALL_ARRAYS
            if small_chunk:  # the done chunk may be the damaged one
                self._write_small_afresh(d, "done", None)
            else:
                self._array(d.split, "done")[d.first:d.end] = False
            for name in ("truth", "labels", "snapshots"):
                arr = self._array(d.split, name)
                for m in range(d.first, d.end):
                    key = arr.metadata.encode_chunk_key((m,) + (0,) * (arr.ndim - 1))
                    (self.path / d.split / name / key).unlink(missing_ok=True)
            if small_chunk:
                seeds = layouts[d.split].map_seeds if d.split in layouts else None
                for name in SMALL_ARRAYS:
                    if name != "done":
                        self._write_small_afresh(d, name, seeds)
        self.repaired = list(damage)

    def _write_small_afresh(self, d: Damage, name: str, seeds: np.ndarray | None) -> None:
        """Delete the chunk(s) of small array ``name`` over maps ``d.first..d.end-1`` and write
        their fill values (``map_seed``: the layout's seeds)."""
        arr = self._array(d.split, name)
        step = arr.chunks[0]
        for c in range(d.first // step, (d.end - 1) // step + 1):
            key = arr.metadata.encode_chunk_key((c,) + (0,) * (arr.ndim - 1))
            (self.path / d.split / name / key).unlink(missing_ok=True)
        sl = slice(d.first, d.end)
        if name == "map_seed" and seeds is not None:
            arr[sl] = seeds[sl]
        else:
            arr[sl] = np.full((d.end - d.first, *arr.shape[1:]), _FILL[name], arr.dtype)

    def _split(self, split: str) -> dict[str, Any]:
        if split not in self._arrays:
            self._arrays[split] = {name: self._array(split, name) for name in (
                "truth", "labels", "snapshots", *SMALL_ARRAYS)}
        return self._arrays[split]

    def _array(self, split: str, name: str):
        """An array opened to write every chunk, even one that holds only the fill value
        (zarr's default skips those, and a missing small chunk must mean damage)."""
        return self._root[split][name].with_config({"write_empty_chunks": True})

    def done(self, split: str) -> np.ndarray:
        self.flush()
        return np.asarray(self._split(split)["done"][:], dtype=bool)

    def write_map(self, split: str, block: MapBlock) -> None:
        """Store one map's block and its checksums, then mark it done (the order is what
        makes resume safe)."""
        arrays = self._split(split)
        m = int(block.map_index)
        snaps = arrays["snapshots"]
        expected = snaps.shape[1:]
        if block.snapshots.shape != expected:
            raise InputError(
                f"map {split}/{m}: snapshots shape {block.snapshots.shape}, expected {expected}"
            )
        truth = np.ascontiguousarray(block.truth, dtype=np.uint8)
        labels = np.ascontiguousarray(block.labels, dtype=np.int32)
        snapshots = np.ascontiguousarray(block.snapshots, dtype=np.uint8)
        coverage = np.asarray(block.coverage, dtype=np.float32)
        time_s = np.asarray(block.time_s, dtype=np.float32)
        valid = np.asarray(block.valid, dtype=bool)
        snap_sums = np.array([[checksum(s) for s in row] for row in snapshots], dtype=np.uint64)
        seeds = self._seeds(split)
        sums = np.array([checksum(truth), checksum(labels),
                         record_checksum(coverage, time_s, valid, seeds[m], snap_sums)], np.uint64)
        arrays["truth"][m] = truth
        arrays["labels"][m] = labels
        if split not in self._encoders:
            self._encoders[split] = _ShardEncoder.for_array(snaps)
        encoder = self._encoders[split]
        if encoder is not None:
            encoder.write(m, snapshots)
        else:
            snaps[m] = snapshots
        pending = self._pending.setdefault(split, [])
        pending.append((m, {"coverage": coverage, "time_s": time_s, "valid": valid,
                            "snapshot_checksum": snap_sums, "checksum": sums}))
        if len(pending) >= self.flush_maps:
            self._flush_split(split)

    def flush(self) -> None:
        """Write the buffered small rows of every split, then their ``done`` flags."""
        for split in list(self._pending):
            self._flush_split(split)

    def _flush_split(self, split: str) -> None:
        """The small rows of the maps written since the last flush, chunk by chunk of
        :data:`SMALL_CHUNK_MAPS` maps (one read-modify-write per chunk and array, where writing
        each map's row costs one each), and only then ``done``."""
        pending = self._pending.pop(split, [])
        if not pending:
            return
        arrays = self._split(split)
        maps = np.array([m for m, _ in pending])
        for name in ("coverage", "time_s", "valid", "snapshot_checksum", "checksum", "done"):
            arr = arrays[name]
            step = arr.chunks[0]
            for chunk in np.unique(maps // step):
                lo, hi = int(chunk * step), int(min((chunk + 1) * step, arr.shape[0]))
                block = np.asarray(arr[lo:hi])
                for m, rows in pending:
                    if lo <= m < hi:
                        block[m - lo] = True if name == "done" else rows[name]
                arr[lo:hi] = block

    def _seeds(self, split: str) -> np.ndarray:
        """The split's ``map_seed`` column (read once: it never changes after creation)."""
        if split not in self._seed_cache:
            self._seed_cache[split] = np.asarray(self._split(split)["map_seed"][:], dtype=np.uint64)
        return self._seed_cache[split]


def _remove_partial_files(path: Path) -> None:
    """Delete temporary files a killed zarr write left behind (they are never read)."""
    for dirpath, _dirs, files in os.walk(path):
        for name in files:
            if name.endswith(".partial"):
                Path(dirpath, name).unlink(missing_ok=True)


@dataclass
class _Small:
    """The small per-map arrays of one split as read, and the damage found in them."""

    arrays: dict[str, np.ndarray]
    damage: list[Damage]


class SnapshotStore:
    """A read-only view of a data set store (see the module docstring for the schema).

    Every read of map data is checked against the map's checksums (module docstring).  The
    small per-map arrays of a split are read and checked once, at its first use; open a new
    ``SnapshotStore`` to see maps written since.
    """

    def __init__(self, path: Path, group) -> None:
        self.path = path
        self._root = group
        self.attrs: dict[str, Any] = dict(group.attrs)
        self.splits: list[str] = sorted(
            name for name in group.group_keys() if "snapshots" in group[name]
        )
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
        try:
            group = zarr.open_group(str(path), mode="r")
        except Exception as exc:  # zarr raises several types for a bad store
            raise InputError(f"{path} is not a readable zarr group: {exc}") from None
        fmt = group.attrs.get("format")
        if fmt in OLD_FORMATS:
            raise DataError(
                f"dataset store {path} has the old format {fmt!r} (no checksums, so damage "
                f"cannot be detected); regenerate it with `genexplore dataset generate --out NEW`"
            )
        if fmt != DATASET_FORMAT:
            raise InputError(
                f"{path} has format {fmt!r}; this version of genexplore reads {DATASET_FORMAT!r}"
            )
        return cls(path, group)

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
                problem = None
                if not (self.path / split / name / key).is_file():
                    problem = f"chunk {key} is missing"
                else:
                    try:
                        out[lo:hi] = arr[lo:hi]
                    except _DECODE_ERRORS as exc:
                        problem = f"chunk {key} cannot be decoded ({_one_line(exc)})"
                if problem is not None:
                    damage.append(Damage(split, lo, hi, name, problem))
                    out[lo:hi] = _FILL[name]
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


def _dir_size(path: Path) -> int:
    total = 0
    for dirpath, _dirs, files in os.walk(path):
        for name in files:
            try:
                total += os.path.getsize(os.path.join(dirpath, name))
            except OSError:
                pass
    return total
