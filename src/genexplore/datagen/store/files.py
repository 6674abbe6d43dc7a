"""The store's files, checked before zarr sees them: its metadata and every chunk file.

Zarr trusts a store's files: it reads a ``zarr.json`` with ``json.loads`` (a damaged one ends
in a ``JSONDecodeError``, a removed attribute in a ``KeyError``, an edited shape in a
``MemoryError`` or a broadcast error), and it reads a chunk file whatever it is (a symlink to
``/dev/zero`` is read for ever, a fifo blocks the read for ever).  So a store is opened here
first (:func:`read_metadata`), and zarr then reads it through :class:`CheckedStore`.

Metadata.  :func:`read_metadata` reads the root's, every split's and every array's
``zarr.json`` (regular files of at most :data:`MAX_METADATA_BYTES`, JSON nested at most
``core.fileio.MAX_JSON_DEPTH`` deep) and checks them against the schema (:mod:`.schema`): the
split attributes' types and ranges (levels strictly increasing fractions in (0, 1), as the
generator makes them; maps and rollouts within the generator's bounds), and each array's
shape, dtype and chunks against what the split's attributes give (:func:`.schema.array_specs`).
Any problem is one :class:`~genexplore.core.errors.DataError` (an ``InputError``) line naming
the store and the file.

Metadata checksums.  The data checksums (:mod:`.schema`) cover the arrays' bytes, not what
says how to read them: reversing a split's ``levels`` would file every snapshot under another
level.  So the writer stores, at creation, the root attribute ``metadata_checksums``
(:data:`METADATA_CHECKSUMS`): for every root attribute (``format``, ``config``, ...), every
split attribute (``"<split>/<attr>"``: ``levels``, ``n_maps``, ``n_rollouts``, ``shape``,
``resolution_m``, ``split_key``) and every array's ``zarr.json`` less its (empty) attributes
(``"<split>/<array>"``: shape, dtype, chunks, codecs, fill value), the checksum
(:func:`.schema.checksum`) of its canonical JSON (sorted keys, no spaces) as 16 hex digits
(:func:`metadata_checksums`).  Its keys also say which splits and arrays the store holds, so a
deleted split or array is found.  A mismatch names the store and the attribute.  The
checksums detect damage and edits, not an attacker (who could recompute them).

Stores without metadata checksums (written by genexplore before they existed, same format
``genexplore-dataset-v2``) are accepted with a :class:`StoreWarning` saying to regenerate them:
every byte of their data is still checked, and their metadata still is against the schema
above (which refuses reversed levels and shapes that do not fit), so only an edit that keeps
the metadata consistent goes unseen; regenerating a paper-scale set costs hours, so refusing
them outright would cost more than the risk.  Their splits are the ones their config names
(else the ones on disk).

Chunk files.  :class:`CheckedStore` is zarr's ``LocalStore`` whose reads open a file
non-blocking, refuse anything that is not a regular file (a symlink, a fifo, a device, a
folder) and one larger than its array's chunk may be (:func:`chunk_bound`: the uncompressed
chunk plus Zstandard's worst-case overhead, per inner chunk of a shard, plus the shard index),
with :class:`ChunkFileError` (a :class:`DataError`) naming the file.  The readers turn it into
damage of the map (:mod:`.reader`), which a resumed writer deletes (a folder too) and writes
again.
"""

from __future__ import annotations

import io
import json
import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.errors import DataError
from genexplore.core.fileio import read_json_file
from genexplore.datagen.store.schema import SMALL_ARRAYS, SplitLayout, array_specs, checksum

METADATA_CHECKSUMS = "metadata_checksums"
"""The root attribute that holds the metadata checksums (module docstring)."""
MAX_METADATA_BYTES = 1_000_000
"""Largest ``zarr.json`` read (the root's holds the config: a few kB)."""
MAX_MAPS = 1_000_000
"""Most maps a split may hold (the generator's bound, ``generate.MAX_SPLIT_MAPS``)."""
MAX_ROLLOUTS = 10_000
"""Most rollouts per map (the generator's bound, ``generate.MAX_ROLLOUTS``)."""
MAX_LEVELS = 1_000
"""Most coverage levels per split (the paper uses 3)."""
MAX_SIDE_CELLS = 100_000
"""Longest side of a map in cells (a 5 km town at 5 cm)."""
ARRAYS = ("truth", "labels", "snapshots", *SMALL_ARRAYS)
"""The arrays every split holds."""
SPLIT_ATTRS = ("levels", "n_maps", "n_rollouts", "shape", "resolution_m", "split_key")
"""The attributes every split holds."""


class StoreWarning(UserWarning):
    """Something a reader of a store should be told that is not damage (one line)."""


class ChunkFileError(DataError):
    """A chunk file that is not a regular file or larger than its chunk may be."""


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def _digest(value: Any) -> str:
    return f"{checksum(np.frombuffer(_canonical(value).encode(), np.uint8)):016x}"


def metadata_checksums(meta: dict[str, Any]) -> dict[str, str]:
    """The metadata checksums (module docstring) of the documents :func:`_documents` read."""
    out: dict[str, str] = {}
    for name, value in meta["root"].items():
        if name != METADATA_CHECKSUMS:
            out[name] = _digest(value)
    for split, doc in meta["splits"].items():
        for name, value in doc["attrs"].items():
            out[f"{split}/{name}"] = _digest(value)
        for name, array_doc in doc["arrays"].items():
            out[f"{split}/{name}"] = _digest({k: v for k, v in array_doc.items() if k != "attributes"})
    return out


def write_metadata_checksums(path: Path, root) -> None:
    """Compute the checksums of the store at ``path`` as written and store them in the root
    attributes of ``root`` (the open zarr group); the writer calls it once, at creation."""
    docs = _documents(path, _root_doc(path)["attributes"], None)
    root.attrs[METADATA_CHECKSUMS] = metadata_checksums(docs)


def _read_doc(store: Path, path: Path) -> dict[str, Any]:
    if not path.exists() and not path.is_symlink():
        raise DataError(f"dataset store {store}: {path} is missing (a damaged store); generate "
                        "the data set again into a new folder")
    doc = read_json_file(path, f"dataset store {store}: metadata file", max_bytes=MAX_METADATA_BYTES,
                         error=DataError)
    if not isinstance(doc, dict):
        raise DataError(f"dataset store {store}: metadata file {path} is no JSON object")
    return doc


def _root_doc(path: Path) -> dict[str, Any]:
    doc = _read_doc(path, path / "zarr.json")
    if doc.get("node_type") != "group" or not isinstance(doc.get("attributes"), dict):
        raise DataError(f"dataset store {path}: {path / 'zarr.json'} is not a zarr group's "
                        "metadata (no node_type 'group' or no attributes)")
    return doc


def _documents(path: Path, root_attrs: dict[str, Any], splits: list[str] | None) -> dict[str, Any]:
    """The root attributes and, per split, its attributes and its arrays' documents."""
    if splits is None:
        splits = sorted(p.name for p in path.iterdir() if p.is_dir() and (p / "zarr.json").is_file())
    out: dict[str, Any] = {"root": root_attrs, "splits": {}}
    for split in splits:
        doc = _read_doc(path, path / split / "zarr.json")
        attrs = doc.get("attributes")
        if doc.get("node_type") != "group" or not isinstance(attrs, dict):
            raise DataError(f"dataset store {path}: {path / split / 'zarr.json'} is not a split's "
                            "metadata (no node_type 'group' or no attributes)")
        arrays = {name: _read_doc(path, path / split / name / "zarr.json") for name in ARRAYS}
        out["splits"][split] = {"attrs": attrs, "arrays": arrays}
    return out


@dataclass
class StoreMeta:
    """What :func:`read_metadata` found: the splits' layouts, the chunk bounds per array
    (``"<split>/<array>"`` -> bytes) and whether the store has metadata checksums."""

    root_attrs: dict[str, Any]
    layouts: dict[str, SplitLayout] = field(default_factory=dict)
    bounds: dict[str, int] = field(default_factory=dict)
    checksummed: bool = True


def _int_attr(where: str, attrs: dict, name: str, low: int, high: int) -> int:
    value = attrs[name]
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise DataError(f"{where}: attribute {name!r} is {value!r}, not an integer in {low}..{high}")
    return value


def _layout(path: Path, split: str, attrs: dict[str, Any]) -> SplitLayout:
    where = f"dataset store {path}: {path / split / 'zarr.json'}"
    missing = [a for a in SPLIT_ATTRS if a not in attrs]
    if missing:
        raise DataError(f"{where} lacks the attribute(s) {', '.join(map(repr, missing))} (damaged "
                        "metadata); generate the data set again into a new folder")
    n_maps = _int_attr(where, attrs, "n_maps", 1, MAX_MAPS)
    n_rollouts = _int_attr(where, attrs, "n_rollouts", 1, MAX_ROLLOUTS)
    levels = attrs["levels"]
    if (not isinstance(levels, list) or not 1 <= len(levels) <= MAX_LEVELS
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < 1
                       for v in levels)
            or any(b <= a for a, b in zip(levels, levels[1:]))):
        raise DataError(f"{where}: attribute 'levels' is {_short(levels)}, not a list of strictly "
                        "increasing coverage fractions in (0, 1) (damaged metadata)")
    shape = attrs["shape"]
    if (not isinstance(shape, list) or len(shape) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_SIDE_CELLS
                       for v in shape)):
        raise DataError(f"{where}: attribute 'shape' is {_short(shape)}, not [H, W] cells of "
                        f"1..{MAX_SIDE_CELLS} (damaged metadata)")
    res = attrs["resolution_m"]
    if not isinstance(res, (int, float)) or isinstance(res, bool) or not (math.isfinite(res) and res > 0):
        raise DataError(f"{where}: attribute 'resolution_m' is {_short(res)}, not a positive "
                        "number (damaged metadata)")
    key = attrs["split_key"]
    if not isinstance(key, int) or isinstance(key, bool):
        raise DataError(f"{where}: attribute 'split_key' is {_short(key)}, not an integer")
    return SplitLayout(name=split, n_maps=n_maps, n_rollouts=n_rollouts,
                       levels=tuple(float(v) for v in levels), shape=(shape[0], shape[1]),
                       resolution_m=float(res), split_key=key,
                       map_seeds=np.zeros(n_maps, np.uint64))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_array(path: Path, layout: SplitLayout, name: str, doc: dict[str, Any]) -> int:
    """Check one array's document against the split's layout; its chunk bound in bytes."""
    file = path / layout.name / name / "zarr.json"
    spec = array_specs(layout)[name]
    try:
        grid = tuple(doc["chunk_grid"]["configuration"]["chunk_shape"])
        codecs = doc["codecs"]
        found = {"node_type": doc["node_type"], "shape": tuple(doc["shape"]),
                 "dtype": doc["data_type"], "chunks": grid}
        inner = grid
        if codecs and isinstance(codecs[0], dict) and codecs[0].get("name") == "sharding_indexed":
            inner = tuple(codecs[0]["configuration"]["chunk_shape"])
    except (KeyError, TypeError, IndexError, AttributeError):
        raise DataError(f"dataset store {path}: {file} is not a zarr array's metadata "
                        "(damaged metadata); generate the data set again into a new folder") from None
    want = {"node_type": "array", "shape": spec.shape, "dtype": spec.dtype,
            "chunks": spec.shards or spec.chunks}
    for key, value in want.items():
        if found[key] != value:
            raise DataError(f"dataset store {path}: {file}: {key} {_short(found[key])} does not fit "
                            f"the split's attributes (expected {_short(value)}; damaged metadata)")
    if inner != spec.chunks:
        raise DataError(f"dataset store {path}: {file}: inner chunks {_short(inner)} do not fit the "
                        f"split's attributes (expected {_short(spec.chunks)}; damaged metadata)")
    return chunk_bound(spec.shards or spec.chunks, spec.chunks, np.dtype(spec.dtype).itemsize)


def zstd_bound(n: int) -> int:
    """Most bytes a Zstandard frame of ``n`` input bytes takes (``ZSTD_compressBound``, plus
    the frame header and checksum)."""
    small = ((128 << 10) - n) >> 11 if n < (128 << 10) else 0
    return n + (n >> 8) + small + 32


def chunk_bound(chunk: tuple[int, ...], inner: tuple[int, ...], itemsize: int) -> int:
    """Most bytes a chunk file may hold: one Zstandard frame per inner chunk, plus a shard's
    index (16 bytes per inner chunk) and its CRC-32C when ``inner`` differs from ``chunk``."""
    per_inner = zstd_bound(math.prod(inner) * itemsize)
    if tuple(inner) == tuple(chunk):
        return per_inner
    n_inner = math.prod(c // i for c, i in zip(chunk, inner))
    return n_inner * (per_inner + 16) + 4


def read_metadata(path: Path) -> StoreMeta:
    """Read and check every metadata file of the store at ``path`` (module docstring); one
    :class:`DataError` line naming the store and the file or attribute otherwise."""
    from genexplore.datagen.store.schema import check_format

    root = _root_doc(path)
    attrs = root["attributes"]
    check_format(path, attrs)
    sums = attrs.get(METADATA_CHECKSUMS)
    meta = StoreMeta(root_attrs=attrs, checksummed=sums is not None)
    if sums is not None:
        if not isinstance(sums, dict) or not all(isinstance(v, str) for v in sums.values()):
            raise DataError(f"dataset store {path}: attribute {METADATA_CHECKSUMS!r} of "
                            f"{path / 'zarr.json'} is malformed (damaged metadata)")
        splits = sorted({k.split("/")[0] for k in sums if "/" in k})
    else:
        splits = _config_splits(attrs)
    for split in splits or []:
        if not (path / split).is_dir():
            raise DataError(f"dataset store {path}: split {split!r} is missing (no folder "
                            f"{path / split}); generate the data set again into a new folder")
    docs = _documents(path, attrs, splits)
    if not docs["splits"]:
        raise DataError(f"dataset store {path} holds no split (a damaged store); generate the data "
                        "set again into a new folder")
    for split, doc in docs["splits"].items():
        layout = _layout(path, split, doc["attrs"])
        meta.layouts[split] = layout
        for name in ARRAYS:
            meta.bounds[f"{split}/{name}"] = _check_array(path, layout, name, doc["arrays"][name])
    if sums is not None:
        found = metadata_checksums(docs)
        for key in sorted(set(sums) | set(found)):
            if sums.get(key) != found.get(key):
                raise DataError(f"dataset store {path}: {_what(path, key)} does not match its "
                                "metadata checksum (edited or damaged metadata); generate the data "
                                "set again into a new folder")
    return meta


def _what(path: Path, key: str) -> str:
    split, sep, name = key.partition("/")
    if not sep:
        return f"root attribute {key!r} ({path / 'zarr.json'})"
    if name in ARRAYS:
        return f"the metadata of array {key} ({path / split / name / 'zarr.json'})"
    return f"attribute {name!r} of split {split!r} ({path / split / 'zarr.json'})"


def _config_splits(attrs: dict[str, Any]) -> list[str] | None:
    """The split names the root ``config`` lists (stores without metadata checksums)."""
    config = attrs.get("config")
    splits = config.get("splits") if isinstance(config, dict) else None
    if isinstance(splits, list) and splits and all(
            isinstance(s, dict) and isinstance(s.get("name"), str) and s["name"].isidentifier()
            for s in splits):
        return sorted(s["name"] for s in splits)
    return None


def _checked_get(root: Path, key: str, bound: int, prototype, byte_range):
    """zarr's ``LocalStore`` read of ``key``, for a regular file of at most ``bound`` bytes
    only (module docstring, "Chunk files"); None when the file does not exist."""
    from zarr.abc.store import OffsetByteRequest, RangeByteRequest, SuffixByteRequest

    path = root / key
    flags = (os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0)
             | getattr(os, "O_CLOEXEC", 0))
    try:
        fd = os.open(path, flags)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:  # ELOOP: a symbolic link (O_NOFOLLOW)
        kind = "a symbolic link" if path.is_symlink() else f"unreadable ({exc.strerror})"
        raise ChunkFileError(f"chunk file {path} is {kind}, not a regular file") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ChunkFileError(f"chunk file {path} is a folder, not a regular file")
        if not stat.S_ISREG(st.st_mode):
            raise ChunkFileError(f"chunk file {path} is not a regular file (a device, fifo or socket)")
        if st.st_size > bound:
            raise ChunkFileError(f"chunk file {path} holds {st.st_size} bytes, more than its "
                                 f"chunk may ({bound})")
        fh = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with fh:
        if byte_range is None:
            data = fh.read(bound)
        else:
            size = fh.seek(0, io.SEEK_END)
            if isinstance(byte_range, RangeByteRequest):
                fh.seek(byte_range.start)
                data = fh.read(max(0, min(byte_range.end, size) - byte_range.start))
            elif isinstance(byte_range, OffsetByteRequest):
                fh.seek(byte_range.offset)
                data = fh.read(bound)
            elif isinstance(byte_range, SuffixByteRequest):
                fh.seek(max(0, size - byte_range.suffix))
                data = fh.read(bound)
            else:
                raise TypeError(f"unexpected byte range {byte_range!r}")
    return prototype.buffer.from_bytes(data)


def checked_store(path: Path, bounds: dict[str, int], *, read_only: bool):
    """A :class:`CheckedStore` over ``path`` (zarr imported only here)."""
    from zarr.core.buffer import default_buffer_prototype
    from zarr.storage import LocalStore

    class CheckedStore(LocalStore):
        """zarr's ``LocalStore`` whose reads are checked and bounded (module docstring)."""

        def __init__(self, root, *, read_only: bool = False, bounds: dict[str, int] | None = None):
            super().__init__(root, read_only=read_only)
            self.bounds = dict(bounds or {})

        def with_read_only(self, read_only: bool = False):
            return type(self)(self.root, read_only=read_only, bounds=self.bounds)

        def _bound(self, key: str) -> int:
            if key.endswith("zarr.json"):
                return MAX_METADATA_BYTES
            prefix = key.split("/c/")[0] if "/c/" in key else key.rpartition("/")[0]
            return self.bounds.get(prefix, MAX_METADATA_BYTES)

        def _read(self, key, prototype, byte_range):
            return _checked_get(self.root, key, self._bound(key), prototype, byte_range)

        async def get(self, key, prototype=None, byte_range=None):
            import asyncio

            if not self._is_open:
                await self._open()
            return await asyncio.to_thread(self._read, key, prototype or default_buffer_prototype(),
                                           byte_range)

        def get_sync(self, key, *, prototype=None, byte_range=None):
            self._ensure_open_sync()
            return self._read(key, prototype or default_buffer_prototype(), byte_range)

        async def get_partial_values(self, prototype, key_ranges):
            import asyncio

            return [await asyncio.to_thread(self._read, key, prototype, byte_range)
                    for key, byte_range in key_ranges]

    return CheckedStore(path, read_only=read_only, bounds=bounds)
