"""Threshold, paired and team-size tables, on hand-built trial logs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from genexplore.experiment import tables
from tests.helpers.trial_logs import accuracy_log, explored_log

A = np.array([210.0, 250.0, 190.0, 300.0, 240.0, 260.0, 230.0, 280.0])
B = np.array([150.0, 170.0, 200.0, 180.0, 160.0, 175.0, 140.0, 190.0])


def test_paired_rows_pair_by_trial_index_and_table_is_written(tmp_path):
    logs = {
        "visible": [accuracy_log(i, t) for i, t in enumerate(A)],
        # trial 2 missing: the others still pair with their own town
        "generative": [accuracy_log(i, B[i]) for i in (0, 1, 3, 4, 5, 6, 7)],
        "constant": [accuracy_log(i, math.nan if i < 3 else 290.0) for i in range(8)],
    }
    rows = tables.paired_rows(logs)
    assert len(rows) == 3 * 9  # 3 pairs x 9 thresholds
    vg = next(r for r in rows if (r["reward_a"], r["reward_b"], r["quantity"], r["threshold_pct"])
              == ("visible", "generative", "predicted-map accuracy", 99.8))
    keep = [0, 1, 3, 4, 5, 6, 7]
    assert vg["towns"] == 7 and vg["n"] == 7
    assert vg["median_diff_s"] == pytest.approx(np.median(A[keep] - B[keep]))
    assert vg["wilcoxon_p"] == pytest.approx(stats.wilcoxon(A[keep] - B[keep]).pvalue)
    vc = next(r for r in rows if (r["reward_a"], r["reward_b"], r["quantity"], r["threshold_pct"])
              == ("visible", "constant", "predicted-map accuracy", 99.8))
    assert (vc["censored_a"], vc["censored_b"], vc["n"]) == (0, 3, 5)

    paths = tables.threshold_table(logs, tmp_path / "thresholds.csv", tmp_path / "thresholds.md")
    assert [p.name for p in paths] == ["thresholds.csv", "thresholds.md", "thresholds_paired.csv"]
    paired = pd.read_csv(paths[2])
    assert list(paired.columns) == list(tables.PAIRED_COLUMNS) and len(paired) == 27
    text = paths[1].read_text()
    assert "## Paired comparisons between rewards" in text and "censored" in text
    p = f"{vg['wilcoxon_p']:.3g}"
    assert "| visible | generative | predicted-map accuracy | 99.8 % | 7/7 | 0 / 0 |" in text
    assert f"| {p} | {vg['ratio_of_medians']:.2f} |" in text
    assert "| visible | constant | predicted-map accuracy | 99.8 % | 5/8 | 0 / 3 |" in text


def test_one_reward_has_no_pairs(tmp_path):
    logs = {"visible": [accuracy_log(0, 100.0)]}
    assert tables.paired_rows(logs) == []
    paths = tables.threshold_table(logs, tmp_path / "t.csv", tmp_path / "t.md")
    assert "nothing to pair" in paths[1].read_text()
    assert pd.read_csv(paths[2]).empty


def test_team_size_rows_and_table(tmp_path):
    logs = {1: {"visible": [explored_log(0, 50.0), explored_log(1, 70.0), explored_log(2, np.nan)]},
            3: {"visible": [explored_log(0, 20.0), explored_log(1, 25.0), explored_log(2, 30.0)]}}
    rows = tables.team_size_rows(logs)
    pick = {r["robots"]: r for r in rows if r["quantity"] == tables.OBSERVED[1] and r["threshold_pct"] == 90}
    assert pick[1]["median_s"] == 70.0 and pick[1]["reached"] == 2 and pick[1]["q75_s"] == math.inf
    assert pick[3]["median_s"] == 25.0 and (pick[3]["q25_s"], pick[3]["q75_s"]) == (20.0, 30.0)
    csv, md = tables.team_size_table(logs, tmp_path / "t.csv", tmp_path / "t.md")
    frame = pd.read_csv(csv)
    assert list(frame.columns) == list(tables.TEAM_SIZE_COLUMNS) and set(frame["robots"]) == {1, 3}
    text = md.read_text()
    assert "| 1 | visible | 90 % | 2/3 | 70.0 | 50.0 - not reached |" in text


def _town_log(trial: int, t99_8: float):
    """:func:`accuracy_log` with a truth: a free 10 x 10 map with one 2 x 2 building."""
    from genexplore.world.grid import FREE, OCCUPIED

    log = accuracy_log(trial, t99_8)
    truth = np.full((10, 10), FREE, np.uint8)
    truth[4:6, 4:6] = OCCUPIED
    log.truth = truth
    return log


def test_first_scan_rows_get_a_note_that_says_why(tmp_path):
    from genexplore.world.grid import FREE, observable_mask

    # accuracy_log is 97 % accurate from t = 0: the 95 % thresholds are met at the first row
    logs = {"visible": [_town_log(i, 100.0 + i) for i in range(3)],
            "generative": [_town_log(i, 80.0 + i) for i in range(3)]}
    rows = tables.threshold_rows(logs)
    marks, notes = tables.first_scan_notes(logs, rows)
    zero = {(r["reward"], r["quantity"], r["threshold_pct"]) for r in rows if r["median_s"] == 0.0}
    assert zero and set(marks) == zero and len(notes) == len({(q, t) for _, q, t in zero})
    truth = logs["visible"][0].truth
    free_share = (truth[observable_mask(truth)] == FREE).mean()  # 96 of 100 cells are observable
    assert tables.all_free_accuracy(logs["visible"][0], "pred_acc_observable") == free_share
    note = notes[marks[("visible", "predicted-map accuracy", 95.0)] - 1]
    assert "met at t = 0 s in 6 of 6 trials" in note and "97.0 % accurate" in note
    assert f"{100 * free_share:.1f} % of the cells scored are free" in note and "all-unknown map" in note
    # no truth to tell (hand-built 4 x 4 unknown maps): only what the log shows, no reason made up
    bare = {"visible": [accuracy_log(i, 100.0) for i in range(2)]}
    _, bare_notes = tables.first_scan_notes(bare, tables.threshold_rows(bare))
    assert bare_notes and not any("cells scored are free" in n for n in bare_notes)

    md = tables.threshold_table(logs, tmp_path / "t.csv", tmp_path / "t.md")[1].read_text()
    mark = marks[("visible", "predicted-map accuracy", 95.0)]
    assert f"| visible | predicted-map accuracy | 95 % | 3/3 | 0.0 [{mark}] |" in md
    assert f"\n[{mark}] predicted-map accuracy, 95 %: met at t = 0 s" in md
    assert "| visible | predicted-map accuracy | 99.8 % | 3/3 | 101.2 |" in md  # others unmarked
    assert list(pd.read_csv(tmp_path / "t.csv").columns) == list(rows[0])  # the CSV keeps its columns


def test_headline_lines_give_the_median_time_to_each_predicted_threshold():
    logs = {"visible": [_town_log(i, 100.0 + 10 * i) for i in range(3)],
            "generative": [_town_log(0, 60.0), _town_log(1, math.nan)]}
    lines = tables.headline_lines(logs)
    assert lines[0].startswith("time to predicted-map accuracy")
    assert lines[1].split() == ["setting", "95", "%", "99", "%", "99.8", "%"]
    visible = next(line for line in lines if line.split()[0] == "visible").split()
    generative = next(line for line in lines if line.split()[0] == "generative").split()
    assert visible == ["visible", "0.0", "*", "110.0", "110.0"]  # accuracy_log: 99 % with 99.8 %
    assert generative == ["generative", "0.0", "*", "60.0", "(1/2)", "60.0", "(1/2)"]
    assert lines[-1].strip().startswith("* met by the first scan's prediction")
    never = {"constant": [_town_log(0, math.nan)]}
    assert tables.headline_lines(never)[2].split()[-2:] == ["-", "(0/1)"]
