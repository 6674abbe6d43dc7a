"""The benchmark runner's target check and JSON file, and the floor plan the mission
benchmark explores (no timings are asserted)."""

import json

import numpy as np
import pytest

from tests.helpers.benchmarks import load_benchmark

_load = load_benchmark


def test_target_met_and_json(tmp_path):
    run = _load("run")
    rows = [
        {"bench": "a", "name": "fast", "value": 120.0, "unit": "x", "target_op": ">=", "target_value": 100},
        {"bench": "a", "name": "slow", "value": 80.0, "unit": "x", "target_op": ">=", "target_value": 100},
        {"bench": "a", "name": "small", "value": 0.5, "unit": "ms", "target_op": "<=", "target_value": 1},
        {"bench": "a", "name": "untargeted", "value": 3.0, "unit": "ms"},
    ]
    assert [run.target_met(r) for r in rows] == [True, False, True, None]
    with pytest.raises(ValueError, match="target_op"):
        run.target_met({"name": "bad", "value": 1.0, "target_op": "<", "target_value": 2})
    import datetime as dt

    path = run.write_json(rows, tmp_path / "r" / "x.json", dt.datetime.now(dt.timezone.utc), [1.0, 1.0, 1.0])
    doc = json.loads(path.read_text())
    assert [r["met"] for r in doc["rows"]] == [True, False, True, None]
    assert doc["machine"]["cpu_count"] >= 1 and len(doc["machine"]["load_avg"]) == 3
    assert "date" in doc and "git_commit" in doc


def test_floor_plan_is_walled_and_connected():
    from scipy import ndimage

    from genexplore.world.grid import FREE, OCCUPIED

    cells = _load("bench_mission").floor_plan()
    assert cells.shape == (600, 600)
    assert (cells[0] == OCCUPIED).all() and (cells[:, -1] == OCCUPIED).all()
    _, n = ndimage.label(cells == FREE)
    assert n == 1  # every room has a door
    walls = (cells == OCCUPIED).mean()
    assert 0.03 < walls < 0.15
    assert np.array_equal(cells, _load("bench_mission").floor_plan())  # deterministic


def test_data_engine_stage_profile_runs_on_one_map():
    """The data-engine benchmark's per-stage profile still follows the generator's code paths
    (it calls their private steps), with every stage timed and their shares summing to one."""
    rows = _load("bench_dataset").stage_profile(1)
    names = [r["name"] for r in rows]
    assert any("town generation" in n for n in names) and any("lidar" in n for n in names)
    assert all(r["value"] >= 0 and r["unit"] == "ms/map" for r in rows)
    shares = [float(r["note"].split(" %")[0]) for r in rows]
    assert abs(sum(shares) - 100.0) < 1.0
