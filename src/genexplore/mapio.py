"""Read and write occupancy maps: ROS ``map_server`` YAML + image, and numpy ``.npz`` / ``.npy``.

Formats, chosen by the file extension:

* ``.yaml`` / ``.yml``: the ROS ``map_server`` format, so users can bring their own maps and
  open ours in ROS tools.  The YAML has ``image`` (path, relative to the YAML's folder),
  ``resolution`` (m/cell), ``origin`` ``[x, y, yaw]``, ``negate`` (0/1),
  ``occupied_thresh``, ``free_thresh`` and optionally ``mode`` (``trinary`` default,
  ``scale``, ``raw``).  Reading follows ``map_server``: a pixel's occupancy is
  ``p = (255 - v) / 255`` (``v / 255`` when ``negate``), averaged over colour channels;
  ``p > occupied_thresh`` is occupied, ``p < free_thresh`` free, anything between unknown.
  In ``scale`` mode a fully transparent pixel is unknown; in ``raw`` mode the pixel value is
  the ROS occupancy value itself (0..100, 255 = unknown) and is thresholded as ``v / 100``.
  Writing uses trinary mode like ``map_saver``: occupied 0 (black), free 254 (white), unknown
  205 (gray), ``occupied_thresh: 0.65``, ``free_thresh: 0.196``, as a PGM (default) or PNG.
  ROS images store the **top** row first while our row 0 is the bottom row, so rows are
  flipped on both read and write.  A yaw other than 0 is refused (rotated maps are not
  supported by :class:`~genexplore.grid.OccupancyGrid`).
  Extras: building labels go in a sidecar ``<stem>.labels.npz`` (array ``labels``, int32, in
  grid orientation) and metadata (generator version, seed ...) under a ``genexplore:`` key.
* ``.npz``: ``cells`` (uint8), ``resolution_m``, ``origin_m``, optional ``labels``, and
  ``metadata`` (a JSON string).
* ``.npy``: the ``cells`` array only (resolution 0.5 m and origin (0, 0) on load).

Writes are atomic (:func:`genexplore.fileio.atomic_path`); for YAML maps everything is
validated and serialised first, then the image, the labels and finally the YAML are written,
so an error leaves no half-written file and a YAML never points at a missing image.  Malformed
files are refused with one line naming the file and the problem.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.errors import InputError
from genexplore.fileio import atomic_path
from genexplore.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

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
    if not path.is_file():
        raise FileNotFoundError(f"map file {path} not found")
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


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"map file {path} is not a readable .npy array ({_short(exc)})") from None


def _short(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()
    return msg[0] if msg else type(exc).__name__


def _load_npz(path: Path) -> MapBundle:
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise InputError(f"map file {path} is not a readable .npz archive ({_short(exc)})") from None
    if "cells" not in arrays:
        raise InputError(f"map file {path} has no 'cells' array (found: {', '.join(arrays) or 'none'})")
    res = float(arrays["resolution_m"]) if "resolution_m" in arrays else DEFAULT_NPY_RESOLUTION_M
    origin_arr = arrays.get("origin_m", np.zeros(2))
    if origin_arr.shape != (2,):
        raise InputError(f"map file {path}: origin_m must hold 2 numbers, got shape {origin_arr.shape}")
    grid = _make_grid(path, arrays["cells"], res, (float(origin_arr[0]), float(origin_arr[1])))
    metadata: dict[str, Any] = {}
    if "metadata" in arrays:
        try:
            metadata = json.loads(str(arrays["metadata"]))
        except json.JSONDecodeError as exc:
            raise InputError(f"map file {path}: metadata is not valid JSON ({exc})") from None
        if not isinstance(metadata, dict):
            raise InputError(f"map file {path}: metadata must be a JSON object")
    labels = None
    if "labels" in arrays:
        try:
            labels = _check_labels(arrays["labels"], grid)
        except ValueError as exc:
            raise InputError(f"map file {path}: {exc}") from None
    return MapBundle(grid, labels, metadata)


def _number(path: Path, doc: dict, key: str) -> float:
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"map file {path}: {key} must be a finite number, got {value!r}")
    return float(value)


def _parse_yaml(path: Path) -> dict[str, Any]:
    import yaml

    try:
        doc = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"map file {path} is not valid YAML ({_short(exc)})") from None
    if not isinstance(doc, dict):
        raise InputError(f"map file {path} must be a YAML mapping with keys {', '.join(REQUIRED_KEYS)}")
    missing = [k for k in REQUIRED_KEYS if k not in doc]
    if missing:
        raise InputError(f"map file {path} is missing key(s): {', '.join(missing)}")
    if not isinstance(doc["image"], str) or not doc["image"].strip():
        raise InputError(f"map file {path}: image must be a file name, got {doc['image']!r}")
    res = _number(path, doc, "resolution")
    if res <= 0:
        raise InputError(f"map file {path}: resolution must be > 0, got {doc['resolution']!r}")
    occ = _number(path, doc, "occupied_thresh")
    free = _number(path, doc, "free_thresh")
    if not (0.0 <= free <= 1.0 and 0.0 <= occ <= 1.0):
        raise InputError(
            f"map file {path}: thresholds must lie in [0, 1], got free_thresh {free}, "
            f"occupied_thresh {occ}"
        )
    if not free < occ:
        raise InputError(
            f"map file {path}: free_thresh ({free}) must be below occupied_thresh ({occ})"
        )
    origin = doc["origin"]
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                   for v in origin)
    ):
        raise InputError(f"map file {path}: origin must be [x, y, yaw] numbers, got {origin!r}")
    if origin[2] != 0:
        raise InputError(
            f"map file {path}: origin yaw {origin[2]} is not supported (only axis-aligned maps, yaw 0)"
        )
    negate = doc["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise InputError(f"map file {path}: negate must be 0 or 1, got {negate!r}")
    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise InputError(f"map file {path}: unknown mode {mode!r}; allowed: {', '.join(MODES)}")
    meta = doc.get(METADATA_KEY, {})
    if not isinstance(meta, dict):
        raise InputError(f"map file {path}: {METADATA_KEY} must be a mapping of metadata")
    return {
        "image": doc["image"], "resolution": res, "origin": (float(origin[0]), float(origin[1])),
        "negate": bool(negate), "occupied_thresh": occ, "free_thresh": free, "mode": mode,
        "metadata": meta,
    }


def _read_image(path: Path, image_path: Path) -> np.ndarray:
    import imageio.v3 as iio

    if not image_path.is_file():
        raise FileNotFoundError(f"map file {path}: image {image_path} not found")
    try:
        img = iio.imread(image_path, plugin="pillow")  # PGM, PNG, BMP, JPEG ...
    except Exception as exc:  # imageio/Pillow raise many types for bad or truncated data
        raise InputError(
            f"map file {path}: image {image_path.name} is not a readable image ({_short(exc)})"
        ) from None
    img = np.asarray(img)
    if img.ndim not in (2, 3) or img.shape[0] < 1 or img.shape[1] < 1 or (
        img.ndim == 3 and img.shape[2] not in (1, 2, 3, 4)
    ):
        raise InputError(f"map file {path}: image {image_path.name} has unsupported shape {img.shape}")
    if img.dtype not in (np.uint8, np.uint16):
        raise InputError(
            f"map file {path}: image {image_path.name} has unsupported pixel type {img.dtype}"
        )
    return img


def image_to_cells(img: np.ndarray, *, negate: bool, occupied_thresh: float, free_thresh: float,
                   mode: str = "trinary") -> np.ndarray:
    """Convert a ``map_server`` image (top row first) to grid cells (row 0 at the bottom)."""
    maxval = 65535.0 if img.dtype == np.uint16 else 255.0
    alpha = None
    if img.ndim == 3:
        channels = img.shape[2]
        if channels in (2, 4):
            alpha = img[..., -1].astype(np.float64) / maxval
            img = img[..., :-1]
        value = img.astype(np.float64).mean(axis=2)
    else:
        value = img.astype(np.float64)
    if mode == "raw":
        occ = value / 100.0
        unknown = value > 100
    else:
        shade = value / maxval
        occ = shade if negate else 1.0 - shade
        unknown = np.zeros(value.shape, dtype=bool)
        if mode == "scale" and alpha is not None:
            unknown = alpha <= 0.0
    cells = np.full(value.shape, UNKNOWN, dtype=np.uint8)
    cells[occ > occupied_thresh] = OCCUPIED
    cells[occ < free_thresh] = FREE
    cells[unknown] = UNKNOWN
    return np.ascontiguousarray(cells[::-1])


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
        try:
            with np.load(side, allow_pickle=False) as data:
                raw = data["labels"]
        except Exception as exc:  # zip, pickle and key errors alike
            raise InputError(f"labels file {side} is not readable ({_short(exc)})") from None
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
