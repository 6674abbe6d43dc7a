"""Read and write occupancy maps: ROS ``map_server`` YAML + image, and numpy ``.npz`` / ``.npy``.

Formats, chosen by the file extension:

* ``.yaml`` / ``.yml``: the ROS ``map_server`` format, so users can bring their own maps and
  open ours in ROS tools.  The YAML has ``image`` (path, absolute or relative to the YAML's
  folder; it must be a regular file whose first bytes announce PNG, PGM/PPM/PBM, BMP, JPEG,
  GIF or TIFF),
  ``resolution`` (m/cell), ``origin`` ``[x, y, yaw]``, ``negate`` (0/1),
  ``occupied_thresh``, ``free_thresh`` and optionally ``mode`` (``trinary`` default,
  ``scale``, ``raw``).  Reading follows ``map_server``: a pixel's occupancy is
  ``p = (255 - v) / 255`` (``v / 255`` when ``negate``), averaged over colour channels;
  ``p > occupied_thresh`` is occupied, ``p < free_thresh`` free, anything between unknown.
  A 1-bit image (PNG, PBM, BMP, TIFF) reads as black 0 / white 255; a 16-bit one (PNG, TIFF,
  or a PGM whose maxval lies above 255) on its own scale, ``p = (65535 - v) / 65535``
  (Pillow scales a PGM's maxval to the full 16 bits, as ``map_server`` normalises by it).
  In ``scale`` mode a fully transparent pixel is unknown; in ``raw`` mode the pixel value is
  the ROS occupancy value itself (0..100, 255 = unknown) and is thresholded as ``v / 100``.
  Writing uses trinary mode like ``map_saver``: occupied 0 (black), free 254 (white), unknown
  205 (gray), ``occupied_thresh: 0.65``, ``free_thresh: 0.196``, as a PGM (default) or PNG.
  ROS images store the **top** row first while our row 0 is the bottom row, so rows are
  flipped on both read and write.  A yaw other than 0 is refused (rotated maps are not
  supported by :class:`~genexplore.world.grid.OccupancyGrid`).
  Extras: building labels go in a sidecar ``<stem>.labels.npz`` (array ``labels``, int32, in
  grid orientation) and metadata (generator version, seed ...) under a ``genexplore:`` key.
* ``.npz``: ``cells`` (uint8), ``resolution_m``, ``origin_m``, optional ``labels``, and
  ``metadata`` (a JSON string).
* ``.npy``: the ``cells`` array only (resolution 0.5 m and origin (0, 0) on load).

Limits, checked before anything large is read or allocated: a map holds at most
:data:`genexplore.world.grid.MAX_CELLS` cells (taken from the image, ``.npy`` or ``.npz`` header);
an array header must also name the dtype its array needs (``uint8`` cells, integer labels) and
no more bytes than follow it in the file (or the ``.npz`` member), so a header of a wide dtype
(``|V120``: 3 GB for 25 M cells) in a small or sparse file is refused from its first bytes;
``resolution`` lies in [:data:`MIN_RESOLUTION_M`, :data:`MAX_RESOLUTION_M`] and each origin
coordinate within +-:data:`MAX_ORIGIN_M`; a YAML file has at most :data:`MAX_YAML_BYTES`
bytes, no aliases (``*name``) and at most :data:`MAX_YAML_DEPTH` levels of nesting.  Numeric
YAML fields accept numeric strings (PyYAML reads ``5e-2`` as text; ``map_server`` reads it as
a number), and ``negate`` must be the integer 0 or 1 (``map_server`` refuses ``true``).

Writes are atomic (:func:`genexplore.core.fileio.atomic_path`); for YAML maps everything is
validated and serialised first, then the image, the labels and finally the YAML are written,
so an error leaves no half-written file and a YAML never points at a missing image.  Malformed
files are refused with one line naming the file and the problem.
"""

from __future__ import annotations

import functools
import io
import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.config import check_int, check_number
from genexplore.core.errors import InputError
from genexplore.core.fileio import (
    MAX_TEXT_BYTES,
    atomic_path,
    check_array_bytes,
    npy_header,
    open_regular,
    parse_json,
    read_bounded,
    read_npz,
)
from genexplore.world.grid import FREE, MAX_CELLS, OCCUPIED, UNKNOWN, OccupancyGrid, check_cell_count

#: Pixel values written for each state (ROS map_saver, trinary mode).
PIXEL_OCCUPIED = 0
PIXEL_FREE = 254
PIXEL_UNKNOWN = 205
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196
MODES = ("trinary", "scale", "raw")
YAML_SUFFIXES = (".yaml", ".yml")
IMAGE_FORMATS = ("pgm", "png")
REQUIRED_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
METADATA_KEY = "genexplore"
DEFAULT_NPY_RESOLUTION_M = 0.5
#: Accepted cell sizes (m): 1 mm to 1 km.  Outside this range a value is a typo or a unit
#: mistake (``1e-300`` and ``1e300`` were accepted once and gave nonsense distances).
MIN_RESOLUTION_M = 1e-3
MAX_RESOLUTION_M = 1e3
#: Largest accepted ``|x|`` or ``|y|`` of a map origin (m): 10 000 km, any place on Earth in a
#: projected frame, while ``origin + cells * resolution`` stays exact enough in float64.
MAX_ORIGIN_M = 1e7
#: Largest map YAML or config file read (bytes); real ones are a few hundred bytes.
MAX_YAML_BYTES = MAX_TEXT_BYTES
#: Deepest nesting accepted in a YAML/JSON file (a town's metadata nests 3 levels).
MAX_YAML_DEPTH = 32
#: Largest non-map array read from an .npz (resolution, origin, metadata JSON), in bytes.
MAX_SMALL_ARRAY_BYTES = 4_000_000


@dataclass(frozen=True, eq=False)
class MapBundle:
    """A map with its optional per-building ``labels`` (int32, 0 = none) and ``metadata``."""

    grid: OccupancyGrid
    labels: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)


def labels_path(yaml_path: str | Path) -> Path:
    """The labels sidecar of a YAML map: ``<stem>.labels.npz`` beside it."""
    p = Path(yaml_path)
    return p.with_name(p.stem + ".labels.npz")


def _check_labels(labels: np.ndarray | None, grid: OccupancyGrid) -> np.ndarray | None:
    if labels is None:
        return None
    labels = np.asarray(labels)
    if labels.shape != grid.shape:
        raise InputError(f"labels shape {labels.shape} differs from grid shape {grid.shape}")
    if not np.issubdtype(labels.dtype, np.integer) or (labels.size and labels.min() < 0):
        raise InputError("labels must be non-negative integers (0 = no building)")
    return labels.astype(np.int32, copy=False)


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in YAML_SUFFIXES:
        return "yaml"
    if suffix in (".npz", ".npy"):
        return suffix[1:]
    raise InputError(
        f"map file {path}: unknown extension {path.suffix!r}; allowed: .yaml, .yml, .npz, .npy"
    )


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def save_map(
    path: str | Path,
    grid: OccupancyGrid,
    *,
    labels: np.ndarray | None = None,
    metadata: dict[str, Any] | None = None,
    image_format: str = "pgm",
) -> Path:
    """Write ``grid`` (plus optional labels and metadata) to ``path``; the format follows the
    extension (``.yaml``/``.yml`` with a ``<stem>.pgm`` or ``.png`` image, ``.npz``, ``.npy``).

    Returns ``path``.  ``.npy`` holds the cells only, so labels or metadata are refused there.
    """
    path = Path(path)
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    kind = _kind(path)
    # the range every reader accepts, so no map is written that cannot be read back
    check_number(f"map file {path}: resolution_m", grid.resolution_m, low=MIN_RESOLUTION_M,
                 high=MAX_RESOLUTION_M)
    labels = _check_labels(labels, grid)
    metadata = _plain_metadata(path, metadata)
    if kind == "yaml":
        return _save_yaml(path, grid, labels, metadata, image_format)
    if kind == "npz":
        meta_json = json.dumps(metadata, sort_keys=True)
        arrays: dict[str, np.ndarray] = {
            "cells": grid.cells,
            "resolution_m": np.float64(grid.resolution_m),
            "origin_m": np.asarray(grid.origin_m, dtype=np.float64),
            "metadata": np.asarray(meta_json),
        }
        if labels is not None:
            arrays["labels"] = labels
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)
        return path
    if labels is not None or metadata:
        raise InputError(f"{path}: a .npy map holds cells only; use .npz or .yaml for labels/metadata")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.save(fh, grid.cells, allow_pickle=False)
    return path


def _plain_metadata(path: Path, metadata: dict[str, Any] | None) -> dict[str, Any]:
    """``metadata`` as plain JSON types (tuples become lists, numpy scalars numbers)."""
    if metadata is None:
        return {}
    if not isinstance(metadata, dict):
        raise InputError(f"metadata for {path} must be a dict, got {type(metadata).__name__}")

    def default(obj: Any) -> Any:
        if isinstance(obj, (np.generic, np.ndarray)):
            return obj.tolist()
        raise TypeError(f"cannot store a {type(obj).__name__}")

    try:
        return json.loads(json.dumps(metadata, default=default))
    except (TypeError, ValueError) as exc:
        raise InputError(f"metadata for {path} is not JSON/YAML-serialisable: {exc}") from None


def grid_to_image(grid: OccupancyGrid) -> np.ndarray:
    """The trinary ``map_server`` image of ``grid``: ``uint8``, top row first."""
    img = np.full(grid.shape, PIXEL_UNKNOWN, dtype=np.uint8)
    img[grid.cells == FREE] = PIXEL_FREE
    img[grid.cells == OCCUPIED] = PIXEL_OCCUPIED
    return np.ascontiguousarray(img[::-1])


def _save_yaml(path: Path, grid: OccupancyGrid, labels: np.ndarray | None,
               metadata: dict[str, Any], image_format: str) -> Path:
    import imageio.v3 as iio
    import yaml

    if image_format not in IMAGE_FORMATS:
        raise InputError(f"unknown image_format {image_format!r}; allowed: {', '.join(IMAGE_FORMATS)}")
    image_path = path.with_suffix("." + image_format)
    doc: dict[str, Any] = {
        "image": image_path.name,
        "mode": "trinary",
        "resolution": float(grid.resolution_m),
        "origin": [float(grid.origin_m[0]), float(grid.origin_m[1]), 0.0],
        "negate": 0,
        "occupied_thresh": OCCUPIED_THRESH,
        "free_thresh": FREE_THRESH,
    }
    if metadata:
        doc[METADATA_KEY] = metadata
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    # Encode the image in memory first so an encoder error leaves nothing behind.
    buf = io.BytesIO()
    iio.imwrite(buf, grid_to_image(grid), extension="." + image_format)
    with atomic_path(image_path) as tmp:
        tmp.write_bytes(buf.getvalue())
    side = labels_path(path)
    if labels is not None:
        with atomic_path(side) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, labels=labels)
    elif side.exists():
        side.unlink()  # a stale sidecar from an earlier map must not be picked up
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def load_map(path: str | Path) -> OccupancyGrid:
    """Read the grid of a map file (``.yaml``/``.yml``, ``.npz``, ``.npy``)."""
    return load_map_bundle(path).grid


def load_map_bundle(path: str | Path) -> MapBundle:
    """Read a map with its labels (``None`` if absent) and metadata (``{}`` if absent)."""
    path = Path(path)
    kind = _kind(path)
    if kind == "yaml":
        return _load_yaml(path)
    if kind == "npy":
        cells = _load_npy(path)
        return MapBundle(_make_grid(path, cells, DEFAULT_NPY_RESOLUTION_M, (0.0, 0.0)))
    return _load_npz(path)


def _make_grid(path: Path, cells: np.ndarray, res: float, origin: tuple[float, float]
               ) -> OccupancyGrid:
    try:
        return OccupancyGrid(cells, res, origin)
    except ValueError as exc:
        raise InputError(f"map file {path}: {exc}") from None


def _short(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return msg[0] if msg else type(exc).__name__


# -- YAML ------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _yaml_loader() -> type:
    """PyYAML's SafeLoader without aliases and with bounded nesting.

    ``safe_load`` builds only plain types, but an alias (``*name``) repeats its anchor's whole
    subtree, so a few hundred bytes of nested aliases (a "billion laughs") expand to billions
    of nodes; and every nesting level costs a recursion, so ``[[[[...`` ends in a
    ``RecursionError``.  Neither has a use in a map or a config file, so both are refused
    while the document is composed, before anything is built.
    """
    import yaml
    from yaml.composer import ComposerError
    from yaml.events import AliasEvent

    class Loader(yaml.SafeLoader):
        _depth = 0

        def compose_node(self, parent, index):  # type: ignore[no-untyped-def]
            if self.check_event(AliasEvent):
                event = self.peek_event()
                raise ComposerError(None, None, f"YAML aliases (*{event.anchor}) are not allowed",
                                    event.start_mark)
            if self._depth >= MAX_YAML_DEPTH:
                raise ComposerError(None, None, f"nesting deeper than {MAX_YAML_DEPTH} levels",
                                    self.peek_event().start_mark)
            self._depth += 1
            try:
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

    return Loader


def _yaml_problem(exc: Exception) -> str:
    """One line for a PyYAML error: the problem and where (its own text spans several lines)."""
    problem = getattr(exc, "problem", None)
    mark = getattr(exc, "problem_mark", None)
    if problem:
        return f"{problem} at line {mark.line + 1}, column {mark.column + 1}" if mark else problem
    return _short(exc)


def read_yaml_file(path: str | Path, what: str = "file", *,
                   max_bytes: int | None = None) -> Any:
    """The plain data (dict, list, str, number ...) of a YAML or JSON file, read safely.

    Only a regular file of at most ``max_bytes`` (default :data:`MAX_YAML_BYTES`) is read; it
    must be UTF-8; aliases and nesting deeper than :data:`MAX_YAML_DEPTH` are refused (see
    :func:`_yaml_loader`).  Every problem is one :class:`InputError` line starting with
    ``what`` and the path.
    """
    import yaml

    path = Path(path)
    raw = read_bounded(path, what, max_bytes)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{what} {path} is not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
            f"{exc.start})"
        ) from None
    try:
        return yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise InputError(f"{what} {path} is not valid YAML ({_yaml_problem(exc)})") from None


def _yaml_number(path: Path, key: str, value: Any, low: float | None = None,
                 high: float | None = None) -> float:
    """A number from a map YAML.  ``map_server`` reads these fields with yaml-cpp, which does
    not care how a scalar is typed, so a numeric string (PyYAML reads ``5e-2``, without a
    dot, as text) is accepted like a number."""
    name = f"map file {path}: {key}"
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            raise InputError(f"{name} must be a number, got {value!r}") from None
    return check_number(name, value, low=low, high=high)


def _parse_yaml(path: Path) -> dict[str, Any]:
    doc = read_yaml_file(path, "map file")
    if not isinstance(doc, dict):
        raise InputError(f"map file {path} must be a YAML mapping with keys {', '.join(REQUIRED_KEYS)}")
    missing = [k for k in REQUIRED_KEYS if k not in doc]
    if missing:
        raise InputError(f"map file {path} is missing key(s): {', '.join(missing)}")
    if not isinstance(doc["image"], str) or not doc["image"].strip():
        raise InputError(f"map file {path}: image must be a file name, got {doc['image']!r}")
    res = _yaml_number(path, "resolution", doc["resolution"], MIN_RESOLUTION_M, MAX_RESOLUTION_M)
    occ = _yaml_number(path, "occupied_thresh", doc["occupied_thresh"], 0.0, 1.0)
    free = _yaml_number(path, "free_thresh", doc["free_thresh"], 0.0, 1.0)
    if not free < occ:
        raise InputError(
            f"map file {path}: free_thresh ({free}) must be below occupied_thresh ({occ})"
        )
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise InputError(f"map file {path}: origin must be [x, y, yaw] numbers, got {origin!r}")
    ox, oy = (_yaml_number(path, f"origin {axis}", v, -MAX_ORIGIN_M, MAX_ORIGIN_M)
              for axis, v in zip("xy", origin[:2]))
    yaw = _yaml_number(path, "origin yaw", origin[2])
    if yaw != 0:
        raise InputError(
            f"map file {path}: origin yaw {origin[2]} is not supported (only axis-aligned maps, yaw 0)"
        )
    negate = doc["negate"]
    if isinstance(negate, str) and negate.strip() in ("0", "1"):
        negate = int(negate)
    # map_server reads negate as an integer (yaml-cpp refuses ``true``), so a YAML bool is
    # refused here too rather than silently taken as 1.
    negate = check_int(f"map file {path}: negate (0 or 1, as in ROS map_server)", negate, 0, 1)
    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode not in MODES:
        raise InputError(f"map file {path}: unknown mode {mode!r}; allowed: {', '.join(MODES)}")
    meta = doc.get(METADATA_KEY, {})
    if not isinstance(meta, dict):
        raise InputError(f"map file {path}: {METADATA_KEY} must be a mapping of metadata")
    return {
        "image": doc["image"], "resolution": res, "origin": (ox, oy),
        "negate": bool(negate), "occupied_thresh": occ, "free_thresh": free, "mode": mode,
        "metadata": meta,
    }


# -- images ----------------------------------------------------------------------------------
def _image_format(head: bytes) -> str | None:
    """The image format a file's first bytes announce, or ``None``."""
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "PNG"
    if len(head) >= 3 and head[:1] == b"P" and head[1:2] in (b"1", b"2", b"3", b"4", b"5", b"6") \
            and head[2:3] in (b" ", b"\t", b"\n", b"\r", b"#"):
        return "PNM"
    if head.startswith(b"BM"):
        return "BMP"
    if head.startswith(b"\xff\xd8\xff"):
        return "JPEG"
    if head.startswith((b"GIF87a", b"GIF89a")):
        return "GIF"
    if head.startswith((b"II*\x00", b"MM\x00*")):
        return "TIFF"
    return None


def _read_image(path: Path, image_path: Path) -> np.ndarray:
    """The pixels of a map's image; its header is checked before the pixels are read.

    Order of checks: a regular file (no device or folder), magic bytes of a known format
    (a text file such as ``/etc/passwd`` is refused after 16 bytes), then the size Pillow reads
    from the header (``Image.open`` is lazy) against :data:`~genexplore.world.grid.MAX_CELLS`, and
    only then the decode.  Pillow's own decompression-bomb limit (``Image.MAX_IMAGE_PIXELS``,
    about 89 M pixels) is process-wide and lies above ours, so it is left alone: its warning
    is silenced and its error reported like our limit.
    """
    import imageio.v3 as iio
    from PIL import Image

    where = f"map file {path}: image"
    with open_regular(image_path, where) as fh:
        head = fh.read(16)
        fmt = _image_format(head)
        if fmt is None:
            raise InputError(
                # the bytes themselves are not echoed: the path may name a secret file
                f"{where} {image_path} is not an image file (its header matches none of PNG, "
                f"PGM/PPM/PBM, BMP, JPEG, GIF, TIFF)"
            )
        fh.seek(0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            try:
                with Image.open(fh) as im:
                    width, height = im.size
                    mode = im.mode
            except Image.DecompressionBombError:
                raise InputError(
                    f"{where} {image_path.name} declares more pixels than Pillow's "
                    f"decompression-bomb limit, and more than the limit of {MAX_CELLS} cells "
                    f"(genexplore.world.grid.MAX_CELLS)"
                ) from None
            except (OSError, ValueError, SyntaxError, EOFError) as exc:
                raise InputError(
                    f"{where} {image_path.name} is not a readable {fmt} image ({_short(exc)})"
                ) from None
            check_cell_count(f"{where} {image_path.name}", (height, width))
            fh.seek(0)
            try:
                # index 0: the first frame only, so an animated GIF/PNG cannot multiply the size
                img = iio.imread(fh, plugin="pillow", index=0)
            except Exception as exc:  # imageio/Pillow raise many types for bad or truncated data
                raise InputError(
                    f"{where} {image_path.name} is not a readable image ({_short(exc)})"
                ) from None
    img = np.asarray(img)
    if img.ndim not in (2, 3) or img.shape[0] < 1 or img.shape[1] < 1 or (
        img.ndim == 3 and img.shape[2] not in (1, 2, 3, 4)
    ):
        raise InputError(f"{where} {image_path.name} has unsupported shape {img.shape}")
    if img.dtype == np.bool_:
        # a 1-bit image (Pillow mode "1": PNG, PBM, BMP, TIFF): black 0, white 255, as an
        # 8-bit reader (map_server's) sees it
        img = np.where(img, np.uint8(255), np.uint8(0))
    elif img.dtype == np.int32 and (mode.startswith("I;16") or (mode == "I" and fmt == "PNM")):
        # Pillow hands a 16-bit PGM (maxval above 255, scaled to 0..65535) as 32-bit integers
        if img.size and (int(img.min()) < 0 or int(img.max()) > 65535):
            raise InputError(f"{where} {image_path.name} has 16-bit pixels outside 0..65535")
        img = img.astype(np.uint16)
    if img.dtype not in (np.uint8, np.uint16):
        raise InputError(f"{where} {image_path.name} has unsupported pixel type {img.dtype}")
    return img


# -- numpy files -----------------------------------------------------------------------------
def _check_npy_header(what: str, key: str, shape: tuple[int, ...], dtype: np.dtype) -> None:
    """Refuse an array header before its data is allocated.  The grid arrays (``cells``,
    ``labels``) must be 2-D within :data:`MAX_CELLS`, ``cells`` of dtype ``uint8`` and
    ``labels`` of an integer dtype (so at most 8 bytes a cell: a header of a wide dtype such
    as ``|V120`` would otherwise cost gigabytes before the dtype is refused); the small
    arrays (resolution, origin, metadata) at most :data:`MAX_SMALL_ARRAY_BYTES`.  The caller
    then checks the bytes against the file's size
    (:func:`genexplore.core.fileio.check_array_bytes`)."""
    if key in ("cells", "labels"):
        if len(shape) != 2:
            raise InputError(f"{what} must be 2-D [rows, cols], got shape {shape}")
        check_cell_count(what, shape)
        if key == "cells" and dtype != np.uint8:
            raise InputError(f"{what} must have dtype uint8 with values in {{0 unknown, 1 free, "
                             f"2 occupied}}, got dtype {dtype}")
        if key == "labels" and dtype.kind not in "iu":
            raise InputError(f"{what} must be non-negative integers (0 = no building), got "
                             f"dtype {dtype}")
        return
    n_bytes = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if n_bytes > MAX_SMALL_ARRAY_BYTES:
        raise InputError(f"{what} declares shape {shape} of {dtype}, larger than "
                         f"{MAX_SMALL_ARRAY_BYTES} bytes")


def _load_npy(path: Path) -> np.ndarray:
    from numpy.lib import format as npformat

    with open_regular(path, "map file") as fh:
        try:
            shape, dtype = npy_header(fh)
        except (ValueError, OSError, EOFError) as exc:
            raise InputError(f"map file {path} is not a readable .npy array ({_short(exc)})") from None
        _check_npy_header(f"map file {path}: cells", "cells", shape, dtype)
        check_array_bytes(f"map file {path}", shape, dtype, os.fstat(fh.fileno()).st_size - fh.tell())
        fh.seek(0)
        try:
            return npformat.read_array(fh, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise InputError(f"map file {path} is not a readable .npy array ({_short(exc)})") from None


def _read_npz(path: Path, what: str, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The arrays ``keys`` present in an ``.npz`` (others are not read), with ``_found``: the
    names of all it holds; each header is checked (:func:`_check_npy_header`, then its bytes
    against the member's size) before its data is read."""
    arrays, found = read_npz(
        path, what, keys,
        check=lambda key, shape, dtype: _check_npy_header(f"{what} {path}: array {key}", key,
                                                          shape, dtype))
    arrays["_found"] = np.asarray(sorted(found))
    return arrays


def _npz_number(path: Path, key: str, arr: np.ndarray, low: float, high: float) -> float:
    name = f"map file {path}: {key}"
    if arr.shape != ():
        raise InputError(f"{name} must be one number, got an array of shape {arr.shape}")
    return check_number(name, arr.item(), low=low, high=high)


def _load_npz(path: Path) -> MapBundle:
    arrays = _read_npz(path, "map file", ("cells", "labels", "resolution_m", "origin_m", "metadata"))
    found = [str(v) for v in arrays.pop("_found")]
    if "cells" not in arrays:
        raise InputError(f"map file {path} has no 'cells' array (found: {', '.join(found) or 'none'})")
    res = DEFAULT_NPY_RESOLUTION_M
    if "resolution_m" in arrays:
        res = _npz_number(path, "resolution_m", arrays["resolution_m"], MIN_RESOLUTION_M,
                          MAX_RESOLUTION_M)
    origin_arr = arrays.get("origin_m", np.zeros(2))
    if origin_arr.shape != (2,):
        raise InputError(f"map file {path}: origin_m must hold 2 numbers, got shape {origin_arr.shape}")
    origin = tuple(_npz_number(path, f"origin_m[{i}]", origin_arr[i], -MAX_ORIGIN_M, MAX_ORIGIN_M)
                   for i in range(2))
    grid = _make_grid(path, arrays["cells"], res, origin)  # type: ignore[arg-type]
    metadata: dict[str, Any] = {}
    if "metadata" in arrays:
        meta = arrays["metadata"]
        if meta.shape != () or meta.dtype.kind != "U":
            raise InputError(f"map file {path}: metadata must be one JSON string, got an array "
                             f"of shape {meta.shape} and dtype {meta.dtype}")
        metadata = parse_json(str(meta), f"map file {path}: metadata")
        if not isinstance(metadata, dict):
            raise InputError(f"map file {path}: metadata must be a JSON object")
    labels = None
    if "labels" in arrays:
        try:
            labels = _check_labels(arrays["labels"], grid)
        except ValueError as exc:
            raise InputError(f"map file {path}: {exc}") from None
    return MapBundle(grid, labels, metadata)


def image_to_cells(img: np.ndarray, *, negate: bool, occupied_thresh: float, free_thresh: float,
                   mode: str = "trinary") -> np.ndarray:
    """Convert a ``map_server`` image (top row first) to grid cells (row 0 at the bottom).

    A pixel's state depends only on the sum of its colour channels (and, in ``scale`` mode,
    on whether its alpha is 0), so the state is computed once per possible sum and looked up:
    the same float64 arithmetic as per pixel, without float64 images of the whole map (a
    25 M-cell RGBA map would need 800 MB for one of them).
    """
    maxval = 65535 if img.dtype == np.uint16 else 255
    alpha_zero = None
    if img.ndim == 3:
        if img.shape[2] in (2, 4):
            alpha_zero = img[..., -1] == 0
            img = img[..., :-1]
        n_channels = img.shape[2]
        key = img[..., 0] if n_channels == 1 else img.sum(axis=2, dtype=np.uint32)
    else:
        n_channels = 1
        key = img
    # the channel mean of each possible sum, exactly as numpy's float64 mean computes it
    value = np.arange(maxval * n_channels + 1, dtype=np.float64) / n_channels
    if mode == "raw":
        occ = value / 100.0
        unknown = value > 100
    else:
        shade = value / float(maxval)
        occ = shade if negate else 1.0 - shade
        unknown = np.zeros(value.shape, dtype=bool)
    lut = np.full(value.shape, UNKNOWN, dtype=np.uint8)
    lut[occ > occupied_thresh] = OCCUPIED
    lut[occ < free_thresh] = FREE
    lut[unknown] = UNKNOWN
    cells = lut[key[::-1]]
    if mode == "scale" and alpha_zero is not None:
        cells[alpha_zero[::-1]] = UNKNOWN
    return np.ascontiguousarray(cells)


def _load_yaml(path: Path) -> MapBundle:
    spec = _parse_yaml(path)
    image_path = Path(spec["image"])
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    img = _read_image(path, image_path)
    if spec["mode"] == "raw" and img.dtype != np.uint8:
        raise InputError(f"map file {path}: raw mode needs an 8-bit image, got {img.dtype}")
    cells = image_to_cells(
        img, negate=spec["negate"], occupied_thresh=spec["occupied_thresh"],
        free_thresh=spec["free_thresh"], mode=spec["mode"],
    )
    grid = _make_grid(path, cells, spec["resolution"], spec["origin"])
    labels = None
    side = labels_path(path)
    if side.exists():
        arrays = _read_npz(side, "labels file", ("labels",))
        if "labels" not in arrays:
            raise InputError(f"labels file {side} has no 'labels' array")
        raw = arrays["labels"]
        if raw.shape != grid.shape:
            raise InputError(
                f"labels file {side} has shape {raw.shape}, but image {image_path.name} of "
                f"{path.name} is {grid.shape}"
            )
        try:
            labels = _check_labels(raw, grid)
        except ValueError as exc:
            raise InputError(f"labels file {side}: {exc}") from None
    return MapBundle(grid, labels, dict(spec["metadata"]))
