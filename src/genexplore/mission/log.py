"""The trial log: what one trial leaves behind, how it is saved and read back, and the recorder
that builds it step by step.

On disk a trial log is one folder::

    log.json          format tag, the resolved MissionConfig, meta (map frame, starts, town,
                      end reason, wall-clock timing)
    series.parquet    one row per prediction step (and t = 0): SERIES_COLUMNS + robot x/y
    arrays.npz        trajectory, truth, final team map and entropy, snapshots, frames, and
                      the prediction of every prediction step (``pred/``)

The folder appears whole or not at all (written into a hidden sibling, then renamed).

**Every step's prediction.**  A snapshot keeps its prediction in full (``float32``), but there
are only a few snapshots, so a replay or a recording that showed only those would show, at
t = 300 s, the prediction of 122.5 s.  The log therefore also keeps the prediction of every
logged row (each prediction step and t = 0), compactly:

* quantised to ``uint8``: ``q = round(255 * p)`` for the occupancy probability ``p`` (clipped
  to [0, 1]), so ``q / 255`` is within 0.002 of ``p`` and ``q >= 128`` exactly when
  ``p >= 0.5``, the threshold every accuracy and error colour uses;
* stored only when it changed: ``pred/row`` (``int32 [P]``) is the series row at which each
  stored prediction was first made; it holds until the next one (a row repeats the one before
  it when the predictor gave the same quantised map);
* as a difference from the one stored before: ``pred/delta`` (``uint8 [P, H, W]``) holds the
  first map, then each map minus the previous one modulo 256 (mostly zeros between two steps,
  which the archive's deflate packs to almost nothing); the reader adds them back modulo 256.

:attr:`TrialLog.predictions` holds them decoded (``maps``, ``row``, ``time_s``).  A log written
before these existed has none (``predictions`` is ``None``) and readers fall back to the
snapshots.  These arrays are additions: every other array and the series are as before.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.errors import DataError, InputError
from genexplore.mission.config import MissionConfig

LOG_FORMAT = "genexplore-trial-v2"
#: Logs written before the uncertainty signals existed: their config lacks the fields below, and
#: they ran the paper's belief with no reward floor, whatever today's defaults are.
_V1_FORMAT = "genexplore-trial-v1"
_V1_DEFAULTS = {"reward_fallback_weight": 0.0, "augment": False, "scored_signals": []}

#: The logged metrics (keys of :func:`genexplore.world.metrics.exploration_metrics`).
METRIC_COLUMNS = ("explored", "pred_acc_observable", "pred_acc_all", "obs_acc_observable", "obs_acc_all")
SERIES_COLUMNS = (
    "time_s",
    "explored",
    "pred_acc_observable",
    "pred_acc_all",
    "obs_acc_observable",
    "obs_acc_all",
    "n_tasks",
    "n_messages",
    "converged",
)
#: Columns a trial log has when the code that wrote it knew them (a log of older code lacks them).
OPTIONAL_SERIES_COLUMNS = ("stalled",)


@dataclass(eq=False)
class TrialLog:
    """What one trial leaves behind; saved by :meth:`save`, read back by :meth:`load`.

    * ``series``: a ``pandas.DataFrame`` with one row per prediction step (and t = 0):
      :data:`SERIES_COLUMNS` plus ``x_<i>``/``y_<i>`` robot positions (m), and ``stalled``
      (whether the mission's stall detector saw the team stalled at that step).
    * ``trajectory_m``: ``float32 [S, R, 2]`` robot positions at every time step;
      ``trajectory_time_s``: ``[S]``.
    * ``truth``, ``team_map``: ``uint8 [H, W]`` ground truth and final team map;
      ``entropy``: ``float32 [H, W]`` final generative entropy.
    * ``snapshots``: explored-fraction key (``"0.20"``) -> arrays ``cells``, ``entropy``,
      ``prediction`` (latest predicted occupancy), ``tasks_m [N, 2]``, ``step`` (index into
      the trajectory), ``time_s``, ``explored``.
    * ``frames``: optional animation frames: ``cells [F, H, W]``, ``entropy`` (uint8, 0-255 for
      0-1 bit) ``[F, H, W]``, ``time_s [F]``, ``positions_m [F, R, 2]``.
    * ``meta``: JSON-ready: map frame, starts, town metadata, end reason, wall-clock timing
      (``timing_s``; the only part that differs between two runs with one seed).
    * ``predictions``: the prediction of every logged row, as the module docstring says:
      ``maps`` (``uint8 [P, H, W]``, 0-255 for probability 0-1), ``row`` (``[P]``, the series row
      where each was first made) and ``time_s`` (``[P]``); ``None`` in a log of older code.
    """

    config: MissionConfig
    series: Any
    trajectory_m: np.ndarray
    trajectory_time_s: np.ndarray
    truth: np.ndarray
    team_map: np.ndarray
    entropy: np.ndarray
    snapshots: dict[str, dict[str, np.ndarray]]
    frames: dict[str, np.ndarray] | None
    meta: dict[str, Any]
    predictions: dict[str, np.ndarray] | None = None

    # -- convenience ------------------------------------------------------------------------
    @property
    def resolution_m(self) -> float:
        return float(self.meta["resolution_m"])

    @property
    def origin_m(self) -> tuple[float, float]:
        return tuple(self.meta["origin_m"])  # type: ignore[return-value]

    @property
    def duration_s(self) -> float:
        return float(self.trajectory_time_s[-1])

    def prediction_steps(self) -> tuple[np.ndarray, np.ndarray]:
        """``(time_s [P], uint8 maps [P, H, W])``: the quantised prediction (0-255 for
        probability 0-1) of every logged step where it changed; in a log of older code, which
        kept predictions only at the snapshots, those."""
        if self.predictions is not None:
            return (np.asarray(self.predictions["time_s"], dtype=np.float64),
                    np.asarray(self.predictions["maps"], dtype=np.uint8))
        snaps = list(self.snapshots.values())
        times = np.asarray([float(s["time_s"]) for s in snaps], dtype=np.float64)
        maps = (np.stack([quantise_prediction(s["prediction"]) for s in snaps]) if snaps
                else np.zeros((0,) + np.asarray(self.truth).shape, dtype=np.uint8))
        return times, maps

    def time_to_reach(self, column: str, threshold: float) -> float:
        """First logged time at which ``column`` >= ``threshold``; NaN if never."""
        values = self.series[column].to_numpy()
        hit = np.flatnonzero(values >= threshold - 1e-12)
        return float(self.series["time_s"].iloc[hit[0]]) if hit.size else float("nan")

    # -- persistence ------------------------------------------------------------------------
    def save(self, folder: str | Path) -> Path:
        """Write ``log.json`` (config + meta), ``series.parquet`` and ``arrays.npz`` into ``folder``.

        The folder appears whole or not at all: everything is written into a hidden sibling
        folder that is renamed onto ``folder`` at the end (an existing ``folder`` is replaced).
        """
        folder = Path(folder)
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = folder.parent / f".{folder.name}.tmp-{time.time_ns()}"
        tmp.mkdir()
        try:
            self.series.to_parquet(tmp / "series.parquet", index=False)
            arrays: dict[str, np.ndarray] = {
                "trajectory_m": self.trajectory_m,
                "trajectory_time_s": self.trajectory_time_s,
                "truth": self.truth,
                "team_map": self.team_map,
                "entropy": self.entropy,
            }
            for key, snap in self.snapshots.items():
                for name, arr in snap.items():
                    arrays[f"snap/{key}/{name}"] = np.asarray(arr)
            if self.frames is not None:
                for name, arr in self.frames.items():
                    arrays[f"frames/{name}"] = arr
            if self.predictions is not None:
                arrays["pred/row"] = np.asarray(self.predictions["row"], dtype=np.int32)
                arrays["pred/delta"] = prediction_deltas(self.predictions["maps"])
            np.savez_compressed(tmp / "arrays.npz", **arrays)
            payload = {"format": LOG_FORMAT, "config": self.config.to_dict(), "meta": self.meta}
            (tmp / "log.json").write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
            if folder.exists():
                shutil.rmtree(folder)
            tmp.rename(folder)
        except BaseException as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            if isinstance(exc, OSError):  # name the folder asked for, not the hidden temporary one
                reason = exc.strerror or type(exc).__name__
                raise OSError(exc.errno, f"cannot write the trial log {folder}: {reason}") from None
            raise
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "TrialLog":
        """Read a trial log folder, the one reader of trial logs (export, replay, the experiment's
        tables): every file is read within bounds (regular files only, every array header checked
        before its data is read) and every array and series column is checked for the dtype,
        shape and values its users rely on (:func:`validate_log`).  A folder that fails is one
        :class:`~genexplore.core.errors.DataError` line naming the file and the field."""
        import io

        import pandas as pd

        from genexplore.core.fileio import open_regular, read_json_file, read_npz

        folder = Path(folder)
        path = folder / "log.json"
        if not path.is_file():
            raise FileNotFoundError(f"no trial log in {folder} (missing log.json)")
        payload = read_json_file(path, "trial log", max_bytes=64 << 20, error=DataError)
        if not isinstance(payload, dict) or payload.get("format") not in (LOG_FORMAT, _V1_FORMAT):
            fmt = payload.get("format") if isinstance(payload, dict) else None
            raise InputError(f"{path} is not a genexplore trial log (format {fmt!r})")
        if not isinstance(payload.get("config"), dict):
            raise DataError(f"{path}: the trial log has no config")
        if not isinstance(payload.get("meta"), dict):
            raise DataError(f"{path}: field meta must be an object")
        config_dict = payload["config"]
        if payload["format"] == _V1_FORMAT:  # read it as what it ran, not as today's defaults
            config_dict = {**_V1_DEFAULTS, **config_dict}
            config_dict["entropy"] = {"signal": "paper", **config_dict.get("entropy", {})}
        try:
            config = MissionConfig.from_dict(config_dict)
        except InputError as exc:
            raise DataError(f"{path}: config: {exc}") from None
        for name in ("series.parquet", "arrays.npz"):
            if not (folder / name).is_file():
                raise DataError(f"trial log {folder} is incomplete: {name} is missing")
        series_path = folder / "series.parquet"
        with open_regular(series_path, "trial log series") as fh:  # a regular file, sized first
            size = os.fstat(fh.fileno()).st_size
            if size > MAX_SERIES_BYTES:
                raise DataError(f"{series_path}: {size} bytes, more than a trial log's series holds "
                                f"({MAX_SERIES_BYTES})")
            raw = fh.read(size + 1)
        try:
            import pyarrow.parquet as pq

            shape = pq.ParquetFile(io.BytesIO(raw)).metadata
            if shape.num_rows > MAX_SERIES_ROWS or shape.num_columns > MAX_SERIES_COLUMNS:
                raise DataError(f"{series_path}: {shape.num_rows} rows x {shape.num_columns} columns, "
                                f"more than a trial log holds ({MAX_SERIES_ROWS} x {MAX_SERIES_COLUMNS})")
            series = pd.read_parquet(io.BytesIO(raw))
        except DataError:
            raise
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise DataError(f"{series_path}: damaged ({type(exc).__name__}: {exc})") from None
        npz_path = folder / "arrays.npz"
        data, _ = read_npz(npz_path, "trial log", error=DataError,
                           check=lambda key, shape, dtype: _check_array_header(str(npz_path), key, shape, dtype))
        missing = [k for k in _BASE_ARRAYS if k not in data]
        if missing:
            raise DataError(f"{npz_path}: array {missing[0]} is missing")
        snapshots: dict[str, dict[str, np.ndarray]] = {}
        frames: dict[str, np.ndarray] = {}
        pred: dict[str, np.ndarray] = {}
        for key, arr in data.items():
            if key.startswith("snap/"):
                _, level, name = key.split("/", 2)
                snapshots.setdefault(level, {})[name] = arr
            elif key.startswith("frames/"):
                frames[key.split("/", 1)[1]] = arr
            elif key.startswith("pred/"):
                pred[key.split("/", 1)[1]] = arr
        log = cls(config=config, series=series, snapshots=dict(sorted(snapshots.items())),
                  frames=frames or None, meta=payload["meta"], **{k: data[k] for k in _BASE_ARRAYS})
        validate_log(log, folder, stored_predictions=pred or None)
        return log

    def equals(self, other: "TrialLog", *, ignore_timing: bool = True) -> bool:
        """Same config, series, arrays and meta (wall-clock timing ignored by default)."""
        if self.config != other.config or not self.series.equals(other.series):
            return False
        for name in ("trajectory_m", "trajectory_time_s", "truth", "team_map", "entropy"):
            if not np.array_equal(getattr(self, name), getattr(other, name)):
                return False
        if self.snapshots.keys() != other.snapshots.keys():
            return False
        for key, snap in self.snapshots.items():
            if snap.keys() != other.snapshots[key].keys() or not all(
                np.array_equal(v, other.snapshots[key][k]) for k, v in snap.items()
            ):
                return False
        if (self.frames is None) != (other.frames is None):
            return False
        if self.frames is not None and not all(
            np.array_equal(v, other.frames.get(k)) for k, v in self.frames.items()
        ):
            return False
        if (self.predictions is None) != (other.predictions is None):
            return False
        if self.predictions is not None and not all(
            np.array_equal(self.predictions[k], other.predictions[k]) for k in ("maps", "row", "time_s")
        ):
            return False
        strip = (lambda m: {k: v for k, v in m.items() if k != "timing_s"}) if ignore_timing else (lambda m: m)
        return json.loads(json.dumps(strip(self.meta))) == json.loads(json.dumps(strip(other.meta)))


#: Bounds of what a trial log's files may hold: far above any real trial (the step bound of
#: MissionConfig is 1,000,000 steps; 30 robots give 60 position columns), far below what a
#: tampered header could make the reader allocate.
MAX_SERIES_BYTES = 256 << 20
MAX_SERIES_ROWS = 1_000_001
MAX_SERIES_COLUMNS = 1_000
_BASE_ARRAYS = ("trajectory_m", "trajectory_time_s", "truth", "team_map", "entropy")
#: Array names and the dtype kind each must have (checked from the header, before any data).
_FLOAT_ARRAYS = {"trajectory_m", "trajectory_time_s", "entropy", "frames/time_s", "frames/positions_m"}
_UINT8_ARRAYS = {"truth", "team_map", "frames/cells", "frames/entropy", "pred/delta"}
_SNAP_FLOAT = {"entropy", "prediction", "tasks_m", "time_s", "explored"}
_SNAP_INT = {"step"}
#: The largest cell value of a map: the cell states UNKNOWN 0, FREE 1, OCCUPIED 2.
_MAX_CELL = 2


def _check_array_header(where: str, key: str, shape: tuple[int, ...], dtype: Any) -> None:
    """The dtype an array of a trial log must have, from its header (before its data is read):
    a string or object array where numbers belong is refused by name."""
    if key.startswith("snap/") and key.count("/") >= 2:
        name = key.split("/", 2)[2]
        kinds = "f" if name in _SNAP_FLOAT else "iu" if name in _SNAP_INT else "u" if name == "cells" else "biuf"
    elif key in _FLOAT_ARRAYS:
        kinds = "f"
    elif key in _UINT8_ARRAYS:
        kinds = "u"
    elif key == "pred/row":
        kinds = "iu"
    else:  # an array this code does not know: kept, but only as plain numbers
        kinds = "biuf"
    if dtype.kind not in kinds or (kinds == "u" and dtype != np.uint8):
        want = {"f": "floating-point", "iu": "integer", "u": "uint8", "biuf": "numeric"}[kinds]
        raise DataError(f"{where}: array {key} has dtype {dtype}; a trial log holds {want} numbers there")


def quantise_prediction(prediction: np.ndarray) -> np.ndarray:
    """``uint8`` occupancy ``round(255 * p)`` of a predicted map (``p`` clipped to [0, 1]; a NaN
    counts as 0.5, unknown): ``q >= 128`` exactly where ``p >= 0.5``."""
    p = np.array(prediction, dtype=np.float64)  # a copy: the steps below work in place
    np.nan_to_num(p, copy=False, nan=0.5)
    np.clip(p, 0.0, 1.0, out=p)
    np.multiply(p, 255.0, out=p)
    return np.rint(p, out=p).astype(np.uint8)  # np.round to 0 decimals is rint: half to even


def prediction_deltas(maps: np.ndarray) -> np.ndarray:
    """``uint8 [P, H, W]`` quantised maps as stored: the first, then each minus the one before
    it modulo 256; :func:`prediction_maps` undoes it."""
    maps = np.asarray(maps, dtype=np.uint8)
    out = maps.copy()
    out[1:] -= maps[:-1]  # uint8 arithmetic wraps around modulo 256
    return out


def prediction_maps(deltas: np.ndarray) -> np.ndarray:
    """The quantised maps of :func:`prediction_deltas`'s output (running sums modulo 256)."""
    return np.cumsum(np.asarray(deltas, dtype=np.uint8), axis=0, dtype=np.uint8)


def validate_log(log: TrialLog, folder: str | Path | None = None, *,
                 stored_predictions: dict[str, np.ndarray] | None = None) -> TrialLog:
    """Check that ``log`` holds what its users rely on, or raise one :class:`DataError` line
    naming the file (in ``folder``; "trial log" for a log in memory) and the field.

    Checked: the map frame in ``meta``; the trajectory (``[S, R, 2]`` finite positions, ``[S]``
    finite non-decreasing times, at least one step and one robot); truth, team map and entropy
    (one non-empty ``[H, W]`` shape, cell values among the cell states 0-2, finite entropy); the
    series (at least one row, the columns of :data:`SERIES_COLUMNS` as numbers, finite
    non-decreasing times, finite robot positions); each snapshot's maps, tasks (``[N, 2]``
    finite) and step; the frames (``[F, H, W]`` maps, ``[F]`` finite times, ``[F, R, 2]`` finite
    positions); and the stored predictions (``stored_predictions``, ``pred/`` of arrays.npz),
    which are decoded into ``log.predictions``."""
    base = Path(folder) if folder is not None else None

    def where(name: str) -> str:
        return str(base / name) if base is not None else f"trial log ({name})"

    arrays, series_file, json_file = where("arrays.npz"), where("series.parquet"), where("log.json")

    def fail(file: str, text: str) -> None:
        raise DataError(f"{file}: {text}")

    def finite(file: str, name: str, arr: np.ndarray) -> None:
        a = np.asarray(arr)
        if a.dtype.kind not in "biuf":
            fail(file, f"{name} holds {a.dtype} values, not numbers")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            fail(file, f"{name} holds NaN or infinite values")

    def cells(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
        a = np.asarray(arr)
        if a.shape != shape:
            fail(arrays, f"array {name} has shape {a.shape}; the trial's maps need {shape}")
        if a.dtype != np.uint8:
            fail(arrays, f"array {name} has dtype {a.dtype}; cell states are uint8")
        if a.size and int(a.max()) > _MAX_CELL:
            fail(arrays, f"array {name} holds cell value {int(a.max())}; the cell states are "
                         "0 (unknown), 1 (free) and 2 (occupied)")

    meta = log.meta
    if not isinstance(meta, dict):
        fail(json_file, "field meta must be an object")
    res = meta.get("resolution_m")
    if isinstance(res, bool) or not isinstance(res, (int, float)) or not np.isfinite(res) or res <= 0:
        fail(json_file, f"field meta.resolution_m must be a positive number of metres, not {res!r}")
    origin = meta.get("origin_m")
    if (not isinstance(origin, list) or len(origin) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in origin)):
        fail(json_file, f"field meta.origin_m must be two finite numbers [x, y] in metres, not {origin!r}")

    traj, times = np.asarray(log.trajectory_m), np.asarray(log.trajectory_time_s)
    if traj.ndim != 3 or traj.shape[2] != 2 or traj.shape[0] < 1 or traj.shape[1] < 1:
        fail(arrays, f"array trajectory_m has shape {traj.shape}; it must be [steps >= 1, robots >= 1, 2]")
    finite(arrays, "array trajectory_m", traj)
    if times.shape != traj.shape[:1]:
        fail(arrays, f"array trajectory_time_s has shape {times.shape}; trajectory_m has "
                     f"{traj.shape[0]} steps")
    finite(arrays, "array trajectory_time_s", times)
    if times.size > 1 and (np.diff(times) < 0).any():
        fail(arrays, "array trajectory_time_s goes back in time")
    n_steps, n_robots = traj.shape[:2]

    truth = np.asarray(log.truth)
    if truth.ndim != 2 or truth.size == 0:
        fail(arrays, f"array truth has shape {truth.shape}; it must be a non-empty [rows, columns] map")
    shape = truth.shape
    cells("truth", truth, shape)
    cells("team_map", log.team_map, shape)
    if np.asarray(log.entropy).shape != shape:
        fail(arrays, f"array entropy has shape {np.asarray(log.entropy).shape}; the trial's maps need {shape}")
    finite(arrays, "array entropy", log.entropy)

    series = log.series
    if len(series) == 0:
        fail(series_file, "the series has no rows")
    for column in SERIES_COLUMNS:
        if column not in series.columns:
            fail(series_file, f"column {column} is missing")
    for column in series.columns:
        if series[column].dtype.kind not in "biuf":
            fail(series_file, f"column {column} holds {series[column].dtype} values, not numbers")
    for column in ["time_s"] + [c for c in series.columns if c[:2] in ("x_", "y_")]:
        if not np.isfinite(series[column].to_numpy(dtype=np.float64)).all():
            fail(series_file, f"column {column} holds NaN or infinite values")
    row_times = series["time_s"].to_numpy(dtype=np.float64)
    if (np.diff(row_times) < 0).any():
        fail(series_file, "column time_s goes back in time")

    for level, snap in log.snapshots.items():
        key = f"snap/{level}"
        for name in ("cells", "entropy", "prediction", "tasks_m", "step", "time_s", "explored"):
            if name not in snap:
                fail(arrays, f"array {key}/{name} is missing")
        cells(f"{key}/cells", snap["cells"], shape)
        for name in ("entropy", "prediction"):
            if np.asarray(snap[name]).shape != shape:
                fail(arrays, f"array {key}/{name} has shape {np.asarray(snap[name]).shape}; the trial's "
                             f"maps need {shape}")
            finite(arrays, f"array {key}/{name}", snap[name])
        tasks = np.asarray(snap["tasks_m"])
        if tasks.ndim != 2 or tasks.shape[1] != 2:
            fail(arrays, f"array {key}/tasks_m has shape {tasks.shape}; it must be [tasks, 2]")
        finite(arrays, f"array {key}/tasks_m", tasks)
        for name in ("step", "time_s", "explored"):
            if np.asarray(snap[name]).shape != ():
                fail(arrays, f"array {key}/{name} has shape {np.asarray(snap[name]).shape}; it is one number")
            finite(arrays, f"array {key}/{name}", snap[name])
        if not 0 <= int(snap["step"]) < n_steps:
            fail(arrays, f"array {key}/step is {int(snap['step'])}; the trajectory has {n_steps} steps")
        for name, arr in snap.items():
            finite(arrays, f"array {key}/{name}", arr)

    if log.frames is not None:
        f = log.frames
        for name in ("cells", "entropy", "time_s", "positions_m"):
            if name not in f:
                fail(arrays, f"array frames/{name} is missing")
        ft = np.asarray(f["time_s"])
        if ft.ndim != 1 or ft.size < 1:
            fail(arrays, f"array frames/time_s has shape {ft.shape}; it must be [frames >= 1]")
        finite(arrays, "array frames/time_s", ft)
        cells("frames/cells", f["cells"], (ft.size,) + shape)
        ent = np.asarray(f["entropy"])
        if ent.shape != (ft.size,) + shape or ent.dtype != np.uint8:
            fail(arrays, f"array frames/entropy has shape {ent.shape} of {ent.dtype}; the frames need "
                         f"{(ft.size,) + shape} of uint8")
        pos = np.asarray(f["positions_m"])
        if pos.shape != (ft.size, n_robots, 2):
            fail(arrays, f"array frames/positions_m has shape {pos.shape}; the frames need "
                         f"{(ft.size, n_robots, 2)}")
        finite(arrays, "array frames/positions_m", pos)

    if stored_predictions is not None:
        for name in ("row", "delta"):
            if name not in stored_predictions:
                fail(arrays, f"array pred/{name} is missing")
        row, delta = np.asarray(stored_predictions["row"]), np.asarray(stored_predictions["delta"])
        if row.ndim != 1 or row.size < 1:
            fail(arrays, f"array pred/row has shape {row.shape}; it must be [predictions >= 1]")
        if delta.shape != (row.size,) + shape:
            fail(arrays, f"array pred/delta has shape {delta.shape}; the predictions need {(row.size,) + shape}")
        if int(row.min()) < 0 or int(row.max()) >= len(series) or (np.diff(row) <= 0).any():
            fail(arrays, f"array pred/row must be increasing series rows in [0, {len(series)})")
        log.predictions = {"maps": prediction_maps(delta), "row": row.astype(np.int64),
                           "time_s": row_times[row]}
    elif log.predictions is not None:
        p = log.predictions
        maps, row = np.asarray(p["maps"]), np.asarray(p["row"])
        if maps.dtype != np.uint8 or maps.shape != (row.size,) + shape or np.asarray(p["time_s"]).shape != row.shape:
            fail(arrays, f"predictions have shape {maps.shape} of {maps.dtype} for {row.size} rows; "
                         f"they need {(row.size,) + shape} of uint8")
    return log


class TrialRecorder:
    """Collects a running trial's rows, snapshots and animation frames; :meth:`finish` makes the
    :class:`TrialLog`.  It only receives values (maps, positions, numbers), never the mission."""

    def __init__(self, config: MissionConfig, start_positions_m: np.ndarray):
        self.config = config
        self.rows: list[dict[str, Any]] = []
        self.trajectory = [np.asarray(start_positions_m, dtype=np.float64).copy()]
        self.trajectory_time_s = [0.0]
        self.snapshots: dict[str, dict[str, np.ndarray]] = {}
        self._pending_snaps = list(config.snapshot_coverages)
        self._frames: dict[str, list] = {"cells": [], "entropy": [], "time_s": [], "positions_m": []}
        self._next_frame_t = 0.0
        self._pred_maps: list[np.ndarray] = []  # quantised, only where it changed
        self._pred_rows: list[int] = []

    def step(self, t_s: float, positions_m: np.ndarray) -> None:
        """Robot positions after one simulation step."""
        self.trajectory.append(np.asarray(positions_m, dtype=np.float64).copy())
        self.trajectory_time_s.append(t_s)

    def record(self, t_s: float, step: int, metrics: dict[str, float], *, positions_m: np.ndarray,
               team_map: np.ndarray, entropy: np.ndarray, prediction: np.ndarray | None,
               tasks_m: np.ndarray, n_messages: int, converged: bool, stalled: bool = False,
               extra_snapshot: dict[str, np.ndarray] | None = None) -> None:
        """One row of the series (a prediction step), and a snapshot / a frame when one is due.

        ``extra_snapshot`` adds arrays to a snapshot taken now (e.g. every uncertainty signal
        scored at that instant)."""
        row: dict[str, Any] = {"time_s": t_s, **{k: metrics[k] for k in METRIC_COLUMNS},
                               "n_tasks": int(len(tasks_m)), "n_messages": int(n_messages),
                               "converged": bool(converged), "stalled": bool(stalled)}
        for i, (x, y) in enumerate(np.asarray(positions_m, dtype=np.float64)):
            row[f"x_{i}"] = float(x)
            row[f"y_{i}"] = float(y)
        self.rows.append(row)
        if prediction is not None:  # every step's prediction, quantised, kept when it changed
            q = quantise_prediction(prediction)
            if not self._pred_maps or not np.array_equal(q, self._pred_maps[-1]):
                self._pred_maps.append(q)
                self._pred_rows.append(len(self.rows) - 1)
        while self._pending_snaps and metrics["explored"] >= self._pending_snaps[0] - 1e-12:
            level = self._pending_snaps.pop(0)
            snap = {
                "cells": team_map.copy(),
                "entropy": np.asarray(entropy).astype(np.float32),
                "prediction": np.asarray(prediction, dtype=np.float32),
                "tasks_m": np.asarray(tasks_m, dtype=np.float64).reshape(-1, 2),
                "step": np.int64(step),
                "time_s": np.float64(t_s),
                "explored": np.float64(metrics["explored"]),
            }
            snap.update(extra_snapshot or {})
            self.snapshots[f"{level:.2f}"] = snap
        period = self.config.frame_period_s
        if period > 0 and t_s >= self._next_frame_t - 1e-9:
            self._frames["cells"].append(team_map.copy())
            self._frames["entropy"].append(np.round(np.asarray(entropy) * 255).astype(np.uint8))
            self._frames["time_s"].append(t_s)
            self._frames["positions_m"].append(np.asarray(positions_m).astype(np.float32))
            self._next_frame_t += period

    def snapshot_due(self, explored: float) -> bool:
        """True when the next :meth:`record` at this explored fraction takes a snapshot."""
        return bool(self._pending_snaps) and explored >= self._pending_snaps[0] - 1e-12

    def finish(self, *, truth: np.ndarray, team_map: np.ndarray, entropy: np.ndarray,
               meta: dict[str, Any]) -> TrialLog:
        import pandas as pd

        frames = None
        if self._frames["cells"]:
            frames = {
                "cells": np.stack(self._frames["cells"]),
                "entropy": np.stack(self._frames["entropy"]),
                "time_s": np.asarray(self._frames["time_s"], dtype=np.float64),
                "positions_m": np.stack(self._frames["positions_m"]),
            }
        predictions = None
        if self._pred_maps:
            rows = np.asarray(self._pred_rows, dtype=np.int64)
            predictions = {"maps": np.stack(self._pred_maps), "row": rows,
                           "time_s": np.asarray([self.rows[i]["time_s"] for i in rows], dtype=np.float64)}
        return TrialLog(
            config=self.config,
            series=pd.DataFrame(self.rows),
            trajectory_m=np.asarray(self.trajectory, dtype=np.float32),
            trajectory_time_s=np.asarray(self.trajectory_time_s, dtype=np.float64),
            truth=truth.copy(),
            team_map=team_map.copy(),
            entropy=np.asarray(entropy).astype(np.float32),
            snapshots=self.snapshots,
            frames=frames,
            meta=meta,
            predictions=predictions,
        )
