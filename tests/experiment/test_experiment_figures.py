"""Paired threshold statistics and the results figure, on hand-built trial logs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from genexplore.experiment import figures as figs
from genexplore.mission import MissionConfig, TrialLog


def _log(trial: int, t99_8: float, *, slope: float = 1.0) -> TrialLog:
    """A log whose predicted-map accuracy reaches 99.8 % at ``t99_8`` s (never if NaN) and whose
    explored fraction grows linearly with ``slope`` % per second (capped below 100 %)."""
    times = np.arange(0.0, 301.0, 1.25)
    acc = np.where(times >= (t99_8 if math.isfinite(t99_8) else np.inf), 0.999, 0.97)
    explored = np.minimum(0.01 * slope * times, 0.995)
    series = pd.DataFrame({"time_s": times, "explored": explored, "pred_acc_observable": acc,
                           "pred_acc_all": acc, "obs_acc_observable": acc, "obs_acc_all": acc,
                           "n_tasks": 1, "n_messages": 0, "converged": True})
    z = np.zeros((4, 4), np.uint8)
    return TrialLog(config=MissionConfig(predictor="prior"), series=series,
                    trajectory_m=np.zeros((len(times), 1, 2), np.float32), trajectory_time_s=times,
                    truth=z, team_map=z, entropy=z.astype(np.float32), snapshots={}, frames=None,
                    meta={"town": {"seed": [0, trial]}})


A = np.array([210.0, 250.0, 190.0, 300.0, 240.0, 260.0, 230.0, 280.0])
B = np.array([150.0, 170.0, 200.0, 180.0, 160.0, 175.0, 140.0, 190.0])


def test_paired_statistics_match_scipy_on_a_known_vector():
    r = figs.paired_statistics(A, B)
    d = A - B
    assert r["n"] == 8 and r["towns"] == 8 and r["censored_a"] == r["censored_b"] == 0
    assert r["wilcoxon_p"] == pytest.approx(stats.wilcoxon(d, alternative="two-sided").pvalue)
    assert r["median_diff_s"] == pytest.approx(np.median(d)) and r["mean_diff_s"] == pytest.approx(d.mean())
    assert r["ratio_of_medians"] == pytest.approx(np.median(A) / np.median(B))
    assert r["median_diff_lo_s"] <= r["median_diff_s"] <= r["median_diff_hi_s"]
    again = figs.paired_statistics(A, B)
    assert (again["median_diff_lo_s"], again["median_diff_hi_s"]) == (r["median_diff_lo_s"], r["median_diff_hi_s"])


def test_wilcoxon_exact_known_answer():
    # 6 positive distinct differences: the exact two-sided p is 2 / 2**6
    r = figs.paired_statistics([11.0, 12.0, 13.0, 14.0, 15.0, 16.0], [10.0, 10.0, 10.0, 10.0, 10.0, 10.0])
    assert r["wilcoxon_p"] == pytest.approx(2 / 64)
    assert r["median_diff_s"] == pytest.approx(3.5)


def test_censored_towns_are_counted_and_left_out():
    a, b = A.copy(), B.copy()
    a[[0, 3]] = np.nan  # a never reached it in towns 0 and 3
    b[[3, 5]] = np.nan  # b never in towns 3 and 5
    r = figs.paired_statistics(a, b)
    keep = np.array([1, 2, 4, 6, 7])
    assert (r["n"], r["towns"], r["censored_a"], r["censored_b"]) == (5, 8, 2, 2)
    assert r["median_diff_s"] == pytest.approx(np.median(A[keep] - B[keep]))
    assert r["median_a_s"] == pytest.approx(np.median(A[keep]))
    assert math.isnan(r["wilcoxon_p"]) and r["wilcoxon_note"] == "n < 6"  # 5 paired towns


def test_no_p_value_without_differences():
    r = figs.paired_statistics(A, A)
    assert math.isnan(r["wilcoxon_p"]) and r["wilcoxon_note"] == "all differences 0"
    assert r["ratio_of_medians"] == pytest.approx(1.0)
    zero = figs.paired_statistics([0.0] * 6, [0.0] * 6)
    assert math.isnan(zero["ratio_of_medians"])  # 0 / 0
    empty = figs.paired_statistics([math.nan] * 3, [1.0] * 3)
    assert empty["n"] == 0 and empty["censored_a"] == 3 and math.isnan(empty["median_diff_s"])
    with pytest.raises(ValueError, match="paired times"):
        figs.paired_statistics([1.0, 2.0], [1.0])


def test_paired_rows_pair_by_trial_index_and_table_is_written(tmp_path):
    logs = {
        "visible": [_log(i, t) for i, t in enumerate(A)],
        # trial 2 missing: the others still pair with their own town
        "generative": [_log(i, B[i]) for i in (0, 1, 3, 4, 5, 6, 7)],
        "constant": [_log(i, math.nan if i < 3 else 290.0) for i in range(8)],
    }
    rows = figs.paired_rows(logs)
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

    paths = figs.threshold_table(logs, tmp_path / "thresholds.csv", tmp_path / "thresholds.md")
    assert [p.name for p in paths] == ["thresholds.csv", "thresholds.md", "thresholds_paired.csv"]
    paired = pd.read_csv(paths[2])
    assert list(paired.columns) == list(figs.PAIRED_COLUMNS) and len(paired) == 27
    text = paths[1].read_text()
    assert "## Paired comparisons between rewards" in text and "censored" in text
    p = f"{vg['wilcoxon_p']:.3g}"
    assert "| visible | generative | predicted-map accuracy | 99.8 % | 7/7 | 0 / 0 |" in text
    assert f"| {p} | {vg['ratio_of_medians']:.2f} |" in text
    assert "| visible | constant | predicted-map accuracy | 99.8 % | 5/8 | 0 / 3 |" in text


def test_one_reward_has_no_pairs(tmp_path):
    logs = {"visible": [_log(0, 100.0)]}
    assert figs.paired_rows(logs) == []
    paths = figs.threshold_table(logs, tmp_path / "t.csv", tmp_path / "t.md")
    assert "nothing to pair" in paths[1].read_text()
    assert pd.read_csv(paths[2]).empty


def test_results_figure_shows_every_reward(tmp_path):
    names = ["constant", "visible", "generative", "generative-paper", "extra"]
    logs = {name: [_log(i, 100.0 + 20 * k + i, slope=1 + k) for i in range(2)] for k, name in enumerate(names)}
    fig = figs.build_results_figure(logs)
    top, bottom = fig.axes[:2]
    colours = figs.reward_colours(names)
    assert len(set(colours.values())) == 5
    from matplotlib.colors import to_hex

    legend = [t.get_text() for t in top.get_legend().get_texts()]
    assert legend == [f"{figs.reward_label(n)} (n=2)" for n in names]
    for ax, per_reward in ((top, 1), (bottom, 2)):  # bottom: solid + dotted (all cells) per reward
        drawn = [to_hex(line.get_color()) for line in ax.get_lines() if line.get_linestyle() != "--"]
        assert sorted(drawn) == sorted(to_hex(colours[n]) for n in names for _ in range(per_reward))
        assert len(ax.collections) == 5  # one IQR band each
    assert figs.results_figure(logs, tmp_path / "results.png").stat().st_size > 0
