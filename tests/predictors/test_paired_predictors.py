"""benchmarks/paired_predictors.py: paired per-map differences of two predictors."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "paired_predictors.py"


def _module():
    spec = importlib.util.spec_from_file_location("paired_predictors", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_table_pairs_by_map_and_brackets_the_true_difference():
    mod = _module()
    rng = np.random.default_rng(0)
    per_map = {}
    for m in range(30):  # maps differ a lot; the candidate is 0.02 lower on every snapshot
        base = rng.uniform(0.3, 0.9, size=3)
        for metric in mod.METRICS:
            per_map[("reference", metric, m)] = list(base)
            per_map[("candidate", metric, m)] = list(base - 0.02)
    result = {"per_map": per_map, "times": {"reference": [0.04, 0.05], "candidate": [0.02, 0.02]},
              "n_snapshots": 90}
    text = mod.table(result, "lama", "small")
    row = next(line for line in text.splitlines() if line.startswith("| iou_occupied_unknown"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[3] == "-0.0200 [-0.0200, -0.0200]"  # paired: the map-to-map spread cancels
    lo, hi = (float(v) for v in cells[4].split("]")[0].strip("[").split(","))
    assert hi - lo > 0.03  # while each model's own interval over maps is wide
    assert "90 held-out snapshots of 30 maps" in text and "(2.25x)" in text
