"""The trainer's ``log.csv``: one row of averaged scalars per ``log_every`` steps.

Columns: ``step, loss, lr, elapsed_s, samples_per_s``, then whatever extra scalars the family's
``training_loss`` returns.  ``loss`` and the extras are the means over the steps since the
previous row; ``lr`` is that of the row's last step; ``elapsed_s`` counts the wall time of the
runs before a resume too.  The header is written with the first row and kept from then on, so a
resumed run appends under it (a scalar the header lacks is left out, a column the run does not
log stays empty).

Resume.  Rows after the checkpoint's step are dropped (:func:`truncate`): the resumed run
recomputes them identically.  A row a kill cut short (fewer fields than the header) is dropped
with them.  The cut file replaces the old one atomically, so a kill during it loses nothing.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.fileio import atomic_path

FIXED_FIELDS = ("step", "loss", "lr", "elapsed_s", "samples_per_s")
"""The first columns of every log, before the family's extra scalars."""
RECENT_STEPS = 100
"""The model card's final loss is the mean loss over this many last steps."""


class TrainLog:
    """The rows of one training run: collects each step's scalars, appends their means.

    ``started`` is the :func:`time.perf_counter` time the run's first step began (the start of
    the first row's ``samples_per_s`` window).
    """

    def __init__(self, path: Path, batch_size: int, started: float) -> None:
        self.path = path
        self.batch_size = batch_size
        #: the header of the file (None until the first row is written into a new file)
        self.fields: list[str] | None = None
        if path.is_file() and path.stat().st_size:
            with path.open(newline="") as fh:
                self.fields = next(csv.reader(fh), None)
        self._window: list[dict[str, float]] = []
        self._window_start = started
        self._recent: list[float] = []

    def add(self, loss: float, scalars: dict[str, Any]) -> None:
        """One step's loss and its extra scalars."""
        self._recent = (self._recent + [loss])[-RECENT_STEPS:]
        self._window.append({"loss": loss, **{k: float(v) for k, v in scalars.items()}})

    def write(self, step: int, lr: float, elapsed_s: float, now: float) -> dict[str, float]:
        """Append the row of the steps added since the last one (``now``: the current
        :func:`time.perf_counter`); returns the row."""
        window = self._window
        row = {"step": step, "lr": lr, "elapsed_s": round(elapsed_s, 3),
               "samples_per_s": round(len(window) * self.batch_size
                                      / max(now - self._window_start, 1e-9), 3)}
        for key in window[0]:
            row[key] = float(np.mean([w.get(key, np.nan) for w in window]))
        if self.fields is None:
            self.fields = list(FIXED_FIELDS) + [k for k in window[0] if k != "loss"]
            with self.path.open("w", newline="") as fh:
                csv.writer(fh).writerow(self.fields)
        with self.path.open("a", newline="") as fh:
            csv.writer(fh).writerow([row.get(k, "") for k in self.fields])
        self._window, self._window_start = [], now
        return row

    @property
    def final_loss(self) -> float:
        """Mean loss of the last :data:`RECENT_STEPS` steps of this run (NaN before any)."""
        return float(np.mean(self._recent)) if self._recent else float("nan")


def _row_step(row: list[str], width: int) -> float | None:
    """The step of a row, or None for a row cut short by a kill."""
    if len(row) != width:
        return None
    try:
        return float(row[0])
    except ValueError:
        return None


def truncate(path: Path, step: int) -> None:
    """Keep the header and the rows up to ``step`` (module docstring, "Resume")."""
    if not path.is_file():
        return
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return
    width = len(rows[0])
    kept = [rows[0]] + [r for r in rows[1:]
                        if (s := _row_step(r, width)) is not None and s <= step]
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        csv.writer(fh).writerows(kept)


def recent_mean_loss(path: Path, n_steps: int = RECENT_STEPS) -> float:
    """Mean logged loss over roughly the last ``n_steps`` steps of a log (NaN: no rows)."""
    if not path.is_file():
        return float("nan")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return float("nan")
    last = int(rows[-1]["step"])
    vals = [float(r["loss"]) for r in rows if int(r["step"]) > last - n_steps]
    return float(np.mean(vals))
