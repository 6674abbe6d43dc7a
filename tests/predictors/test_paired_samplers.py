"""benchmarks/paired_samplers.py: pooled ratios and map-bootstrap intervals of their differences."""

from __future__ import annotations

import numpy as np

from tests.helpers.benchmarks import load_benchmark


def _counts(mod, tp: int, fp: int, fn: int, tn: int) -> list[int]:
    row = dict.fromkeys(mod.COUNTS, 1)
    row.update(tp_unknown=tp, fp_unknown=fp, fn_unknown=fn, tn_unknown=tn)
    return [row[c] for c in mod.COUNTS]


def test_ratios_pool_counts_and_the_paired_interval_brackets_the_difference():
    mod = load_benchmark("paired_samplers")
    rng = np.random.default_rng(0)
    counts, maps = {}, {0.5: []}
    for m in range(40):  # two snapshots per map; maps differ a lot; the candidate finds 10 more
        for _ in range(2):
            tp = int(rng.integers(20, 200))
            counts.setdefault(("reference", 0.5), []).append(_counts(mod, tp, 50, 100, 850))
            counts.setdefault(("candidate", 0.5), []).append(_counts(mod, tp + 10, 50, 90, 850))
            maps[0.5].append(m)
    result = {"counts": counts, "maps": maps, "cpu": {"reference": [0.5], "candidate": [0.6]}}
    text = mod.table(result, "old", "new", [0.5], n_boot=500, seed=0)
    block = text.split("**accuracy_unknown**")[1]
    row = next(line for line in block.splitlines() if line.startswith("| all |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "80 (40)"
    # pooled as the evaluation pools: sums of counts, not a mean of per-snapshot ratios
    ref = np.asarray(counts[("reference", 0.5)])
    i = mod.COUNTS.index
    expect = (ref[:, i("tp_unknown")] + ref[:, i("tn_unknown")]).sum() / (
        ref[:, [i("tp_unknown"), i("fp_unknown"), i("fn_unknown"), i("tn_unknown")]].sum())
    assert cells[2].startswith(f"{expect:.4f} [")
    diff = float(cells[4].split()[0])
    lo, hi = (float(v) for v in cells[4].split("[")[1].rstrip("]").split(","))
    assert lo <= diff <= hi and lo > 0  # 10 more true positives out of ~1,100 cells, every snapshot
    rlo, rhi = (float(v) for v in cells[2].split("[")[1].rstrip("]").split(","))
    assert (hi - lo) < (rhi - rlo) / 3  # paired: narrower than the reference's own spread
    assert "reference 500, candidate 600" in text
