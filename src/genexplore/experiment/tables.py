"""Tables of the exploration experiment, built from saved trial logs.

* :func:`threshold_table` (rows: :func:`threshold_rows`): time to reach each threshold per
  reward (median, mean, IQR, how many trials reached it) for the predicted map (observable
  cells and all cells) and the observed-only map, beside the paper's figures.  The thresholds
  are the paper's: 95/99/99.8 % predicted-map accuracy and, for the observed-only map,
  90/98/99.6 % explored (the coverage at which counting unknown cells as a 50 % guess gives
  95/99/99.8 % accuracy).
* :func:`paired_rows`: for every pair of rewards and every threshold, the per-town paired
  difference of the time to reach it (trials are paired by trial index: the same town and
  starts for every reward), its median with a bootstrap interval, the Wilcoxon signed-rank
  p-value and the ratio of medians (:func:`genexplore.experiment.stats.paired_statistics`);
  written under the threshold table (:func:`paired_markdown`) and to ``thresholds_paired.csv``.
* :func:`team_size_table` (rows: :func:`team_size_rows`): the team-size sweep's time to each
  threshold per team size, with trials that never reached it counted as later than all
  (:func:`genexplore.experiment.stats.censored_quantile`).

The quantities and their thresholds (:data:`PREDICTED`, :data:`PREDICTED_ALL`,
:data:`OBSERVED`) are defined here and drawn by :mod:`genexplore.experiment.figures`.

A threshold met at t = 0 s, by the first scan's prediction, is noted under the table
(:func:`first_scan_notes`), so that a 0.0 s does not read as a result.  In the towns this is
the 95 % predicted-map accuracy over the observable cells: 97-98 % of a town's observable cells
are free, so a map predicted free wherever it is unseen (lama's and the prior's prediction of an
all-unknown map; ldm and repaint predict some walls there) is already above 95 %.  The note
states the first accuracy and that all-free accuracy, both computed from the trials' logs, and
gives the reason only where the numbers show it.  :func:`headline_lines` is the short form the
``experiment`` and ``demo`` commands print: the median time to each predicted-map threshold per
setting.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from genexplore.core.fileio import atomic_path, atomic_write_text
from genexplore.experiment.stats import MIN_PAIRED, censored_quantile, paired_statistics, trial_index
from genexplore.mission import TrialLog

#: (column, label, thresholds) of the two measured quantities.
PREDICTED = ("pred_acc_observable", "predicted-map accuracy", (0.95, 0.99, 0.998))
PREDICTED_ALL = ("pred_acc_all", "predicted-map accuracy (all cells)", (0.95, 0.99, 0.998))
OBSERVED = ("explored", "explored (observed-only)", (0.90, 0.98, 0.996))
#: The paper's reported times (s): (reward, quantity, threshold) -> (value, IQR or None).  The
#: paper does not say over which cells it scores the predicted map (its "roughly 90 % at the
#: start" matches the all-cells accuracy of an all-free guess), so its figures stand beside both.
_PAPER_PREDICTED = {
    ("generative", 0.998): (147.0, (141.0, 157.0)),
    ("visible", 0.998): (238.0, (204.0, 257.0)),
    ("visible", 0.95): (42.0, None),
    ("visible", 0.99): (110.0, None),
}
PAPER = {
    **{(r, col, th): v for (r, th), v in _PAPER_PREDICTED.items() for col in ("pred_acc_observable", "pred_acc_all")},
    ("visible", "explored", 0.90): (241.0, None),
}


def threshold_rows(logs: dict[str, list[TrialLog]]) -> list[dict]:
    """One row per (reward, quantity, threshold) with the time-to-reach statistics (s)."""
    rows = []
    for reward, runs in logs.items():
        for column, label, thresholds in (PREDICTED, PREDICTED_ALL, OBSERVED):
            for th in thresholds:
                times = np.array([log.time_to_reach(column, th) for log in runs], dtype=np.float64)
                reached = times[np.isfinite(times)]
                paper = PAPER.get((reward, column, th))
                row = {
                    "reward": reward,
                    "quantity": label,
                    "threshold_pct": round(100 * th, 3),
                    "reached": int(reached.size),
                    "trials": int(len(runs)),
                    "median_s": float(np.median(reached)) if reached.size else math.nan,
                    "mean_s": float(reached.mean()) if reached.size else math.nan,
                    "q25_s": float(np.percentile(reached, 25)) if reached.size else math.nan,
                    "q75_s": float(np.percentile(reached, 75)) if reached.size else math.nan,
                    "paper_s": paper[0] if paper else math.nan,
                    "paper_iqr": f"{paper[1][0]:g}-{paper[1][1]:g}" if paper and paper[1] else "",
                }
                rows.append(row)
    return rows


def _column(label: str) -> str:
    return next(column for column, name, _ in (PREDICTED, PREDICTED_ALL, OBSERVED) if name == label)


def all_free_accuracy(log: TrialLog, column: str) -> float:
    """Accuracy of a map predicted free everywhere, over the cells ``column`` scores (the
    observable cells for ``pred_acc_observable``, every cell for ``pred_acc_all``): the share of
    those cells that are free in the trial's truth.  NaN when that cannot be told from the log:
    another column, no such cells, or a map-file trial whose outside cells the log's truth
    shows as walls (``meta["n_outside"]``)."""
    from genexplore.world.grid import FREE, observable_mask

    truth = np.asarray(log.truth)
    if column not in (PREDICTED[0], PREDICTED_ALL[0]) or log.meta.get("n_outside"):
        return math.nan
    scored = observable_mask(truth) if column == PREDICTED[0] else np.ones(truth.shape, dtype=bool)
    n = int(scored.sum())
    return float((truth[scored] == FREE).sum() / n) if n else math.nan


def first_scan_notes(logs: dict[str, list[TrialLog]], rows: list[dict]) -> tuple[dict[tuple, int], list[str]]:
    """Notes on the rows of :func:`threshold_rows` whose median time is 0 s: the threshold was
    met by the first logged row, the first scan's prediction, before any robot moved.  One note
    per (quantity, threshold), over the trials of every setting where it happens.  Returns
    ``{(reward, quantity, threshold_pct): note number}`` and the notes' texts (numbered from 1)."""
    def span(values: list[float], scale: float = 100.0) -> str:
        lo, hi = scale * min(values), scale * max(values)
        return f"{lo:.1f}" if f"{lo:.1f}" == f"{hi:.1f}" else f"{lo:.1f}-{hi:.1f}"

    groups: dict[tuple, list[str]] = {}
    for r in rows:
        if r["median_s"] == 0.0:
            groups.setdefault((r["quantity"], r["threshold_pct"]), []).append(r["reward"])
    marks: dict[tuple, int] = {}
    notes: list[str] = []
    for (label, pct), rewards in groups.items():
        column = _column(label)
        runs = [log for reward in rewards for log in logs[reward]]
        at_zero = sum(log.time_to_reach(column, pct / 100) == 0.0 for log in runs)
        first = [float(log.series[column].iloc[0]) for log in runs]
        explored = [float(log.series["explored"].iloc[0]) for log in runs]
        text = (f"{label}, {pct:g} %: met at t = 0 s in {at_zero} of {len(runs)} trials, by the prediction "
                f"from the first scan ({span(explored)} % explored), which is already {span(first)} % "
                "accurate.")
        free = [all_free_accuracy(log, column) for log in runs]
        if all(math.isfinite(v) for v in free) and min(free) >= pct / 100:
            text += (f" {span(free)} % of the cells scored are free in these maps, so a map predicted free "
                     "wherever it is unseen (what lama and the prior predict for an all-unknown map) is "
                     "this accurate before the robots move: this threshold does not tell the settings apart.")
        notes.append(text)
        for reward in rewards:
            marks[(reward, label, pct)] = len(notes)
    return marks, notes


def headline_lines(logs: dict[str, list[TrialLog]]) -> list[str]:
    """The threshold table's headline as plain-text lines: for each setting, the median time
    (s, over the trials that reached it) to each predicted-map accuracy threshold over the
    observable cells (:data:`PREDICTED`), with reached / trials where some never reached it;
    "-" where none did.  A time met at the first scan is marked and explained in one line."""
    rows = [r for r in threshold_rows(logs) if r["quantity"] == PREDICTED[1]]
    marks, _ = first_scan_notes(logs, rows)
    thresholds = [round(100 * th, 3) for th in PREDICTED[2]]
    width = max([len("setting")] + [len(r["reward"]) for r in rows])
    lines = [f"time to {PREDICTED[1]} (s, median over the trials that reached it):",
             "  " + "setting".ljust(width) + "".join(f"{f'{t:g} %':>16}" for t in thresholds)]
    for reward in dict.fromkeys(r["reward"] for r in rows):
        cells = []
        for t in thresholds:
            r = next(r for r in rows if r["reward"] == reward and r["threshold_pct"] == t)
            text = "-" if not math.isfinite(r["median_s"]) else f"{r['median_s']:.1f}"
            if (reward, r["quantity"], t) in marks:
                text += " *"
            if r["reached"] < r["trials"]:
                text += f" ({r['reached']}/{r['trials']})"
            cells.append(f"{text:>16}")
        lines.append("  " + reward.ljust(width) + "".join(cells))
    if marks:
        lines.append("  * met by the first scan's prediction, before any robot moved (see thresholds.md)")
    return lines


PAIRED_COLUMNS = ("reward_a", "reward_b", "quantity", "threshold_pct", "towns", "n", "censored_a",
                  "censored_b", "median_a_s", "median_b_s", "median_diff_s", "median_diff_lo_s",
                  "median_diff_hi_s", "mean_diff_s", "wilcoxon_p", "wilcoxon_note", "ratio_of_medians")


def _times_by_trial(runs: Sequence[TrialLog], column: str, threshold: float) -> dict[int, float]:
    return {trial_index(log, i): log.time_to_reach(column, threshold) for i, log in enumerate(runs)}


def paired_rows(logs: dict[str, list[TrialLog]]) -> list[dict]:
    """:func:`paired_statistics` for every pair of rewards (in the order given: ``a`` before
    ``b``) and every threshold of :func:`threshold_rows`, over the trials both rewards ran
    (paired by trial index: the same town and starts)."""
    import itertools

    rows = []
    for reward_a, reward_b in itertools.combinations([r for r, runs in logs.items() if runs], 2):
        for column, label, thresholds in (PREDICTED, PREDICTED_ALL, OBSERVED):
            for th in thresholds:
                ta = _times_by_trial(logs[reward_a], column, th)
                tb = _times_by_trial(logs[reward_b], column, th)
                common = sorted(set(ta) & set(tb))
                stats = paired_statistics([ta[i] for i in common], [tb[i] for i in common])
                rows.append({"reward_a": reward_a, "reward_b": reward_b, "quantity": label,
                             "threshold_pct": round(100 * th, 3), **stats})
    return rows


def paired_markdown(rows: list[dict]) -> list[str]:
    """The paired comparisons as Markdown lines (a section under the threshold table)."""
    def fmt(v: float, spec: str = ".1f") -> str:
        return "-" if not math.isfinite(v) else format(v, spec)

    lines = [
        "## Paired comparisons between rewards",
        "",
        "Every reward explores the same towns from the same starts (trial i = town i), so times "
        "are compared town by town. n: towns where both rewards reached the threshold; a town "
        "where one of them never reached it (before the end of its trial) is censored: it is "
        "counted (censored a / b) and left out of every statistic of the row. Difference: "
        "a - b in seconds (> 0: b was sooner), its median over the n towns with a 95 % "
        "percentile-bootstrap interval of the median (fixed seed). p: two-sided Wilcoxon "
        "signed-rank test on the differences (scipy; zero differences dropped); '-' when "
        f"n < {MIN_PAIRED} (the test cannot reach 0.05) or every difference is 0. "
        "Ratio: median(a) / median(b) over the same n towns (> 1: b was that many times sooner).",
        "",
    ]
    if not rows:
        return lines + ["Only one reward has trials: nothing to pair."]
    lines += [
        "| a | b | quantity | threshold | n | censored a / b | median a | median b | median a - b | 95 % CI "
        "| Wilcoxon p | median a / b |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        ci = ("-" if not math.isfinite(r["median_diff_lo_s"])
              else f"{r['median_diff_lo_s']:.1f} to {r['median_diff_hi_s']:.1f}")
        p = fmt(r["wilcoxon_p"], ".3g") if math.isfinite(r["wilcoxon_p"]) else f"- ({r['wilcoxon_note']})"
        lines.append(
            f"| {r['reward_a']} | {r['reward_b']} | {r['quantity']} | {r['threshold_pct']:g} % "
            f"| {r['n']}/{r['towns']} | {r['censored_a']} / {r['censored_b']} | {fmt(r['median_a_s'])} "
            f"| {fmt(r['median_b_s'])} | {fmt(r['median_diff_s'])} | {ci} | {p} | {fmt(r['ratio_of_medians'], '.2f')} |"
        )
    return lines


def threshold_table(logs: dict[str, list[TrialLog]], csv_path: str | Path,
                    md_path: str | Path, paired_csv_path: str | Path | None = None) -> list[Path]:
    """Write the threshold table as CSV and Markdown, with the paired comparisons
    (:func:`paired_rows`) under it and in ``paired_csv_path`` (default: ``thresholds_paired.csv``
    beside ``csv_path``); returns the three paths."""
    import pandas as pd

    rows = threshold_rows(logs)
    frame = pd.DataFrame(rows)
    with atomic_path(csv_path) as tmp:
        frame.to_csv(tmp, index=False)
    if paired_csv_path is None:
        paired_csv_path = Path(csv_path).with_name(f"{Path(csv_path).stem}_paired.csv")
    paired = paired_rows(logs)
    with atomic_path(paired_csv_path) as tmp:
        pd.DataFrame(paired, columns=list(PAIRED_COLUMNS)).to_csv(tmp, index=False)

    def fmt(v: float) -> str:
        return "-" if not math.isfinite(v) else f"{v:.1f}"

    lines = [
        "# Time to reach each accuracy threshold (s)",
        "",
        "Statistics over the trials that reached the threshold (reached / trials). "
        "Observed-only: explored fraction of the observable cells (90 / 98 / 99.6 % explored "
        "is 95 / 99 / 99.8 % accuracy counting unknown cells as a 50 % guess). "
        "Paper: Spinos et al., Section \"Results\".",
        "",
        "| reward | quantity | threshold | reached | median | mean | IQR | paper | paper IQR |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    marks, notes = first_scan_notes(logs, rows)
    for r in rows:
        iqr = "-" if not math.isfinite(r["q25_s"]) else f"{r['q25_s']:.1f}-{r['q75_s']:.1f}"
        mark = marks.get((r["reward"], r["quantity"], r["threshold_pct"]))
        median = fmt(r["median_s"]) + (f" [{mark}]" if mark else "")
        lines.append(
            f"| {r['reward']} | {r['quantity']} | {r['threshold_pct']:g} % | {r['reached']}/{r['trials']} "
            f"| {median} | {fmt(r['mean_s'])} | {iqr} | {fmt(r['paper_s'])} | {r['paper_iqr'] or '-'} |"
        )
    if notes:
        lines += [""] + [f"[{i}] {text}" for i, text in enumerate(notes, 1)]
    lines += [""] + paired_markdown(paired)
    atomic_write_text(md_path, "\n".join(lines) + "\n")
    return [Path(csv_path), Path(md_path), Path(paired_csv_path)]


TEAM_SIZE_COLUMNS = ("robots", "reward", "quantity", "threshold_pct", "trials", "reached",
                     "median_s", "q25_s", "q75_s", "min_s", "max_s")


def team_size_rows(logs: dict[int, dict[str, list[TrialLog]]]) -> list[dict]:
    """One row per (team size, reward, quantity, threshold): the time to reach it over the
    trials (median and IQR with never-reached trials counted as later than all, see
    :func:`censored_quantile`; inf: not reached by that share of trials)."""
    rows = []
    for n in sorted(logs):
        for reward, runs in logs[n].items():
            if not runs:
                continue
            for column, label, thresholds in (PREDICTED, PREDICTED_ALL, OBSERVED):
                for th in thresholds:
                    t = np.array([log.time_to_reach(column, th) for log in runs], dtype=np.float64)
                    reached = t[np.isfinite(t)]
                    rows.append({
                        "robots": int(n), "reward": reward, "quantity": label,
                        "threshold_pct": round(100 * th, 3), "trials": int(t.size),
                        "reached": int(reached.size),
                        "median_s": censored_quantile(t, 0.5),
                        "q25_s": censored_quantile(t, 0.25), "q75_s": censored_quantile(t, 0.75),
                        "min_s": float(reached.min()) if reached.size else math.inf,
                        "max_s": float(reached.max()) if reached.size else math.nan,
                    })
    return rows


def team_size_table(logs: dict[int, dict[str, list[TrialLog]]], csv_path: str | Path,
                    md_path: str | Path) -> list[Path]:
    """:func:`team_size_rows` as CSV and Markdown (one table per quantity; returns both paths)."""
    import pandas as pd

    rows = team_size_rows(logs)
    with atomic_path(csv_path) as tmp:
        pd.DataFrame(rows, columns=list(TEAM_SIZE_COLUMNS)).to_csv(tmp, index=False)

    def fmt(v: float) -> str:
        return "not reached" if v == math.inf else ("-" if not math.isfinite(v) else f"{v:.1f}")

    lines = ["# Time to reach each accuracy threshold against team size (s)", "",
             "The same towns (or maps) and seeds for every team size: trial i of each size starts "
             "from the same cell. Median and interquartile range over the trials, a trial that "
             "never reached the threshold counted as later than every other (\"not reached\": "
             "that share of the trials did not reach it).", ""]
    for _, label, _ in (PREDICTED, PREDICTED_ALL, OBSERVED):
        part = [r for r in rows if r["quantity"] == label]
        if not part:
            continue
        lines += [f"## {label}", "", "| robots | reward | threshold | reached | median | IQR |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for r in part:
            lines.append(f"| {r['robots']} | {r['reward']} | {r['threshold_pct']:g} % | {r['reached']}/{r['trials']} "
                         f"| {fmt(r['median_s'])} | {fmt(r['q25_s'])} - {fmt(r['q75_s'])} |")
        lines.append("")
    atomic_write_text(md_path, "\n".join(lines))
    return [Path(csv_path), Path(md_path)]
