"""The trial log: what one trial leaves behind, how it is saved and read back, and the recorder
that builds it step by step.

On disk a trial log is one folder::

    log.json          format tag, the resolved MissionConfig, meta (map frame, starts, town,
                      end reason, wall-clock timing)
    series.parquet    one row per prediction step (and t = 0): SERIES_COLUMNS + robot x/y
    arrays.npz        trajectory, truth, final team map and entropy, snapshots, frames

The folder appears whole or not at all (written into a hidden sibling, then renamed).
"""

from __future__ import annotations

import json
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
            np.savez_compressed(tmp / "arrays.npz", **arrays)
            payload = {"format": LOG_FORMAT, "config": self.config.to_dict(), "meta": self.meta}
            (tmp / "log.json").write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
            if folder.exists():
                shutil.rmtree(folder)
            tmp.rename(folder)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "TrialLog":
        import pandas as pd

        folder = Path(folder)
        path = folder / "log.json"
        if not path.is_file():
            raise FileNotFoundError(f"no trial log in {folder} (missing log.json)")
        from genexplore.core.fileio import check_npz_headers, read_json_file

        payload = read_json_file(path, "trial log", max_bytes=64 << 20, error=DataError)
        if not isinstance(payload, dict) or payload.get("format") not in (LOG_FORMAT, _V1_FORMAT):
            fmt = payload.get("format") if isinstance(payload, dict) else None
            raise InputError(f"{path} is not a genexplore trial log (format {fmt!r})")
        if not isinstance(payload.get("config"), dict):
            raise DataError(f"{path}: the trial log has no config")
        config_dict = payload["config"]
        if payload["format"] == _V1_FORMAT:  # read it as what it ran, not as today's defaults
            config_dict = {**_V1_DEFAULTS, **config_dict}
            config_dict["entropy"] = {"signal": "paper", **config_dict.get("entropy", {})}
        config = MissionConfig.from_dict(config_dict)
        for name in ("series.parquet", "arrays.npz"):
            if not (folder / name).is_file():
                raise DataError(f"trial log {folder} is incomplete: {name} is missing")
        try:
            series = pd.read_parquet(folder / "series.parquet")
        except Exception as exc:  # pyarrow raises several types for a damaged file
            raise DataError(f"{folder / 'series.parquet'}: damaged ({type(exc).__name__}: {exc})") from None
        snapshots: dict[str, dict[str, np.ndarray]] = {}
        frames: dict[str, np.ndarray] = {}
        import zipfile

        try:
            with np.load(folder / "arrays.npz", allow_pickle=False) as data:
                check_npz_headers(data, "", error=DataError)  # every header, before any data is read
                base = {k: data[k] for k in ("trajectory_m", "trajectory_time_s", "truth", "team_map", "entropy")}
                for key in data.files:
                    if key.startswith("snap/"):
                        _, level, name = key.split("/", 2)
                        snapshots.setdefault(level, {})[name] = data[key]
                    elif key.startswith("frames/"):
                        frames[key.split("/", 1)[1]] = data[key]
        except (zipfile.BadZipFile, KeyError, OSError, EOFError, ValueError) as exc:
            raise DataError(f"{folder / 'arrays.npz'}: damaged ({type(exc).__name__}: {exc})") from None
        return cls(config=config, series=series, snapshots=dict(sorted(snapshots.items())),
                   frames=frames or None, meta=payload["meta"], **base)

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
        strip = (lambda m: {k: v for k, v in m.items() if k != "timing_s"}) if ignore_timing else (lambda m: m)
        return json.loads(json.dumps(strip(self.meta))) == json.loads(json.dumps(strip(other.meta)))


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
        )
