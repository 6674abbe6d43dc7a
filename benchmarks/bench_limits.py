"""The limit table of docs/speed.md as benchmark rows (see :mod:`limits`): this core's peak
GFLOP/s (matmul, convolution) and bandwidth, the predictors' FLOPs, times and achieved
rates, the lidar's cells visited per second and the travel-time search's nodes settled per
second beside their bounds.  ``python benchmarks/run.py limits``; ``python benchmarks/limits.py``
prints the same rows with ``lama``'s breakdown by operator and layer."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


def _limits():
    path = Path(__file__).resolve().parent / "limits.py"
    spec = importlib.util.spec_from_file_location("limits", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["limits"] = mod
    spec.loader.exec_module(mod)
    return mod


def run() -> list[dict]:
    limits = _limits()
    return limits.rows_from(limits.measure())
