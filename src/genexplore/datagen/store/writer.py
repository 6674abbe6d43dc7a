"""Writing a data set store: :class:`StoreWriter`, the single writer, crash-safe and resumable.

The generator (:mod:`genexplore.datagen.generate`) writes a data set (format in :mod:`.schema`)
through :class:`StoreWriter`.

Crash safety.  Zarr's local store writes each file to a temporary name and renames it into
place, so a file is always either its old or its new version.  The single writer stores a
map's truth, labels, snapshots, coverage, time, validity and checksums and only then sets
``done`` (the small rows of up to :data:`FLUSH_MAPS` maps are buffered and written together,
``done`` last, when the writer is opened with ``flush_maps``); a run killed at any moment
leaves some maps without ``done``, and a restart rewrites exactly those (generation is
deterministic, so rewriting is idempotent).  The store skeleton itself is created in a
temporary directory (``.<name>.creating-*``) and renamed into place, so a half-created store
never exists; it writes every chunk of the small per-map arrays, so a chunk file missing later
is damage, and last the metadata checksums (:func:`.files.write_metadata_checksums`), so the
store's attributes and array metadata are covered as written.  The checksums are the one
addition to the files of earlier versions: every other file is byte for byte as before.

Resuming.  An existing store is accepted only when its ``town_version`` and ``config`` equal
the run's, so a rerun with another seed or config is refused instead of mixing two data sets.
Its metadata must pass the reader's checks (:mod:`.files`; damaged metadata is refused with
one line: the layout it would rebuild from cannot be trusted).  It is then verified
(:meth:`~.reader.SnapshotStore.verify`) and its damaged maps are reset to not done, their chunk
files deleted (whatever they became: a folder, a symlink, a fifo), so the run generates them
again.

One writer at a time.  :meth:`StoreWriter.open_or_create` holds an OS file lock
(:func:`genexplore.core.fileio.exclusive_lock`) on ``.<name>.lock`` beside the store
(:func:`lock_file`) until the writer is closed; a second writer is refused at once.  The lock
dies with its process, so a store left by a ``kill -9`` resumes without help.  Only the lock
holder removes leftovers (the ``.creating-*`` folders and zarr's ``*.partial`` files of a
killed run), so two runs can never delete each other's files.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from genexplore.core.config import check_int, config_differences, resume_refused
from genexplore.core.errors import InputError
from genexplore.core.fileio import exclusive_lock
from genexplore.datagen.store.files import checked_store, write_metadata_checksums
from genexplore.datagen.store.reader import Damage, SnapshotStore
from genexplore.datagen.store.schema import (
    DATASET_FORMAT,
    FILL_VALUES,
    SMALL_ARRAYS,
    SMALL_CHUNK_MAPS,
    MapBlock,
    SplitLayout,
    array_specs,
    checksum,
    compressor,
    record_checksum,
)

FLUSH_MAPS = 32
"""The data engine's writer buffers the small rows of up to this many maps and writes them
together (then their ``done`` flags): a run killed before a flush redoes at most these maps."""


class _ShardEncoder:
    """Encodes one map's ``snapshots`` shard as zarr's sharding codec would, in one pass.

    Zarr encodes a shard chunk by chunk through its async codec pipeline, about 1 ms of
    Python per 40 kB chunk (85 ms of the writer's 140 ms per map at paper size), while
    compressing them takes about 10 ms.  For the layout :func:`_create_split` makes (inner
    codecs bytes + zstd, index bytes (little endian) + crc32c at the end) this writes the same
    bytes directly: the chunks' zstd frames in zarr's Morton order, then the ``(offset,
    length)`` index and its CRC-32C.  ``tests/datagen/store/test_writer.py`` checks the files
    are byte for byte the ones zarr writes.  Any other layout (a store made by another version)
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
    """The split's group and arrays (:func:`~.schema.array_specs`), every chunk of the small
    arrays written with its fill value (``map_seed``: the layout's seeds)."""
    grp = root.create_group(layout.name, attributes=layout.attrs())
    comp = compressor()
    full = {"write_empty_chunks": True}
    for name, spec in array_specs(layout).items():
        arr = grp.create_array(name, shape=spec.shape, dtype=spec.dtype, chunks=spec.chunks,
                               shards=spec.shards, compressors=comp, fill_value=spec.fill_value,
                               config=full)
        if name in SMALL_ARRAYS:
            # every chunk is written now, so a chunk file missing later is damage
            arr[:] = (layout.map_seeds if name == "map_seed"
                      else np.full(spec.shape, spec.fill_value, spec.dtype))


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value))


def lock_file(path: str | Path) -> Path:
    """The lock file of the store at ``path``: ``.<name>.lock`` beside it (it exists before
    the store does, so it also guards the store's creation)."""
    path = Path(path)
    return path.parent / f".{path.name}.lock"


class StoreWriter:
    """The single writer of a data set store: creates it (atomically) or resumes it.

    It holds the store's lock (module docstring, "One writer at a time") from
    :meth:`open_or_create` until :meth:`close` (or the end of a ``with`` block).  ``repaired``
    lists the damaged maps found when an existing store was opened; they are marked not done,
    so they are generated again.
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
            store = checked_store(path, reader._meta.bounds, read_only=False)
            writer = cls(path, zarr.open_group(store=store, mode="r+"))
            writer._reset(damage, {s.name: s for s in splits})
            return writer
        tmp = path.parent / f".{path.name}.creating-{uuid.uuid4().hex}"
        try:
            root = zarr.open_group(str(tmp), mode="w", attributes=attrs)
            for layout in splits:
                _create_split(root, layout)
            write_metadata_checksums(tmp, root)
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
                    _remove(self.path / d.split / name / key)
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
            _remove(self.path / d.split / name / key)
        sl = slice(d.first, d.end)
        if name == "map_seed" and seeds is not None:
            arr[sl] = seeds[sl]
        else:
            arr[sl] = np.full((d.end - d.first, *arr.shape[1:]), FILL_VALUES[name], arr.dtype)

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


def _remove(path: Path) -> None:
    """Delete a chunk file, whatever it became: a folder with what it holds, a symlink itself
    (never what it points to), a fifo."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _remove_partial_files(path: Path) -> None:
    """Delete temporary files a killed zarr write left behind (they are never read)."""
    for dirpath, _dirs, files in os.walk(path):
        for name in files:
            if name.endswith(".partial"):
                Path(dirpath, name).unlink(missing_ok=True)
