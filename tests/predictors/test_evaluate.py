"""Evaluation on a tiny store: files written, metrics sane, bad input refused."""

import csv

import numpy as np
import pytest

from genexplore.predictors.evaluate import evaluate, markdown_tables
from tests.helpers.predictors import TINY_LAMA, install_fake_plugins


def block_means(x):
    """A tiny stand-in for the Inception: means of 4 x 4 blocks of channel 0 (16 features)."""
    import torch.nn.functional as F

    return F.adaptive_avg_pool2d(x[:, :1], 4).flatten(1)


@pytest.fixture(scope="module")
def lama_ckpt(tmp_path_factory):
    from genexplore.predictors import make_predictor

    path = tmp_path_factory.mktemp("ckpt") / "tiny_lama"
    make_predictor("lama", **TINY_LAMA).save_pretrained(path)
    return path


def test_tables_csv_and_figure(tiny_store, lama_ckpt, tmp_path):
    res = evaluate(tiny_store, ["prior", str(lama_ckpt)], tmp_path / "eval", max_per_level=3,
                   n_threads=1, progress=False, fid_model=block_means)
    rows = list(csv.DictReader(res.csv_path.open()))
    levels = ["0.2", "0.35", "0.5", "0.65", "0.8", "all"]
    assert [(r["model"], r["level"]) for r in rows] == (
        [("prior", lv) for lv in levels] + [("lama:tiny_lama", lv) for lv in levels])
    for r in rows:
        assert int(r["n_snapshots"]) == (15 if r["level"] == "all" else 3)
        for k in ("accuracy_all", "accuracy_unknown"):
            assert 0.0 <= float(r[k]) <= 1.0
        assert float(r["ms_per_map"]) > 0
    prior = [r for r in rows if r["model"] == "prior"]
    # the prior never predicts an unknown cell occupied: IoU/F1 among unknown cells 0, no
    # unseen building found
    assert all(float(r["iou_occupied_unknown"]) == 0.0 for r in prior)
    assert all(float(r["f1_occupied_unknown"]) == 0.0 for r in prior)
    assert all(float(r["n_found"]) == 0 for r in prior)
    # known cells are restored, so accuracy over all cells is at least the known fraction
    assert all(float(r["accuracy_all"]) >= float(r["accuracy_unknown"]) for r in prior)
    md = res.markdown_path.read_text()
    assert "IoU of the occupied class among unknown cells" in md and "LPIPS" in md
    for r in rows:  # FID beside the other columns, with its N; N < 500 flagged as biased
        assert float(r["fid"]) >= 0.0 and int(r["fid_n"]) == int(r["n_snapshots"])
    assert "### FID of the predicted maps" in md and "(N=3*)" in md and "(N=15*)" in md
    assert "| prior | 0.000 |" in md
    assert res.figure_path.is_file() and res.figure_path.stat().st_size > 1000
    assert (tmp_path / "eval" / "eval_config.json").is_file()
    assert all(0.0 <= float(r["ece_unknown"]) <= 1.0 for r in rows)
    assert "Expected calibration error" in md
    assert (tmp_path / "eval" / "reliability.png").stat().st_size > 1000


def test_prior_accuracy_matches_free_fraction(tiny_store, tmp_path):
    """Prior accuracy on unknown cells = the free fraction of the unknown cells (by hand)."""
    from genexplore.datagen.store import SnapshotStore
    from genexplore.world.grid import FREE, UNKNOWN

    res = evaluate(tiny_store, ["prior"], tmp_path / "e", levels=(0.5,), n_threads=1,
                   figure=False, progress=False, fid=False)
    store = SnapshotStore.open(tiny_store)
    snaps, truths = store.read("test", store.index("test", levels=[0.5]))
    unknown = snaps == UNKNOWN
    expected = (truths[unknown] == FREE).mean()
    assert res.rows[0]["accuracy_unknown"] == pytest.approx(expected)
    # the prior says p = 0 on every unknown cell: one bin, observed frequency = the occupied
    # share of the unknown cells, so its calibration error is exactly that share
    assert res.rows[0]["ece_unknown"] == pytest.approx(1.0 - expected)
    assert res.figure_path is None
    assert not (tmp_path / "e" / "reliability.png").exists()


def test_bad_input(tiny_store, tmp_path):
    with pytest.raises(ValueError, match="unknown predictor|neither"):
        evaluate(tiny_store, ["nope"], tmp_path / "e", progress=False)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        evaluate(tmp_path / "missing.zarr", ["prior"], tmp_path / "e", progress=False)
    with pytest.raises(ValueError, match="level 0.3"):
        evaluate(tiny_store, ["prior"], tmp_path / "e", levels=(0.3,), progress=False)
    with pytest.raises(ValueError, match="no split 'val'"):
        evaluate(tiny_store, ["prior"], tmp_path / "e", split="val", progress=False)
    with pytest.raises(ValueError, match="at least one model"):
        evaluate(tiny_store, [], tmp_path / "e", progress=False)
    assert not (tmp_path / "e").exists()


def test_markdown_handles_missing_values():
    rows = [{"model": "m", "level": 0.2, "n_snapshots": 1, "accuracy_all": 0.5,
             "accuracy_unknown": float("nan"), "iou_occupied_unknown": 0.1,
             "f1_occupied_unknown": 0.2, "unseen_building_recall": float("nan"),
             "ms_per_map": 3.0}]
    md = markdown_tables(rows, (0.2,))
    assert "n/a" in md and "| m | 0.500 | n/a |" in md
    assert np.isnan(rows[0]["accuracy_unknown"])


def test_plugin_name_is_labelled_as_a_name(monkeypatch):
    """A plug-in's name is a name (not 'family:folder') even before its entry points load."""
    from genexplore.predictors import make_predictor
    from genexplore.predictors.evaluate import _label

    prior = make_predictor("prior")  # built first: building loads the entry points
    install_fake_plugins(monkeypatch)
    taken = set()
    assert _label("myprior", prior, taken) == "myprior"
    assert _label("myprior", prior, taken) == "myprior#2"
    assert _label("some/run/final", prior, taken) == "prior:run"


def test_fid_matches_a_hand_computation(tiny_store, tmp_path):
    """FID of the prior's maps = FID of (observation, unknown -> free) against the truths."""
    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors import fid
    from genexplore.world.grid import FREE, UNKNOWN

    res = evaluate(tiny_store, ["prior"], tmp_path / "e", levels=(0.35, 0.8), n_threads=1,
                   figure=False, progress=False, fid_model=block_means)
    store = SnapshotStore.open(tiny_store)
    by_level = {}
    for lv in (0.35, 0.8):
        snaps, truths = store.read("test", store.index("test", levels=[lv]))
        by_level[lv] = (np.where(snaps == UNKNOWN, FREE, snaps).astype(np.uint8), truths)
        row = next(r for r in res.rows if r["level"] == lv)
        assert row["fid_n"] == len(snaps)
        assert row["fid"] == pytest.approx(fid.fid_of_maps(*by_level[lv], block_means), rel=1e-6)
    pooled = [np.concatenate([by_level[lv][i] for lv in (0.35, 0.8)]) for i in (0, 1)]
    row = next(r for r in res.rows if r["level"] == "all")
    assert row["fid"] == pytest.approx(fid.fid_of_maps(*pooled, block_means), rel=1e-6)
    # more of the map seen -> the prior's maps are closer to the truth
    lo, hi = (next(r["fid"] for r in res.rows if r["level"] == lv) for lv in (0.35, 0.8))
    assert hi < lo


def test_fid_without_the_extra_says_not_installed(tiny_store, tmp_path, monkeypatch):
    from genexplore.predictors import fid

    monkeypatch.setattr(fid, "inception_available", lambda: False)
    res = evaluate(tiny_store, ["prior"], tmp_path / "e", levels=(0.5,), n_threads=1,
                   figure=False, progress=False)
    rows = list(csv.DictReader(res.csv_path.open()))
    assert {r["fid"] for r in rows} == {"not installed"}
    assert "| prior | not installed | not installed |" in res.markdown_path.read_text()
    off = evaluate(tiny_store, ["prior"], tmp_path / "f", levels=(0.5,), n_threads=1,
                   figure=False, progress=False, fid=False)
    assert {r["fid"] for r in off.rows} == {"not computed"}
    with pytest.raises(ValueError, match="fid must be true or false"):
        evaluate(tiny_store, ["prior"], tmp_path / "g", fid="yes", progress=False)


def _by_hand(tiny_store, levels):
    from genexplore.datagen.store import SnapshotStore

    store = SnapshotStore.open(tiny_store)
    snaps, truths = store.read("test", store.index("test", levels=list(levels)))
    return snaps, truths


def test_per_sample_columns_of_a_two_sample_model(tiny_store, tmp_path, monkeypatch):
    """K = 2 samples, one all occupied and one all free on the unknown cells: numbers by hand."""
    from genexplore.predictors import fid
    from genexplore.predictors.evaluate import FID_COLUMNS, METRIC_COLUMNS, SAMPLE_COLUMNS
    from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN
    from tests.helpers.predictors import ALL_OR_NOTHING, AllOrNothingPredictor

    install_fake_plugins(monkeypatch, ALL_OR_NOTHING)
    monkeypatch.setattr(AllOrNothingPredictor, "calls", 0)
    images = []

    def counting(x):
        images.append(x.shape[0])
        return block_means(x)

    levels = (0.35, 0.8)
    res = evaluate(tiny_store, ["prior", "allornothing"], tmp_path / "e", levels=levels,
                   n_samples=2, n_threads=1, figure=False, progress=False, fid_model=counting,
                   fid_of="sample")
    snaps, truths = _by_hand(tiny_store, levels)
    n = len(snaps)
    assert AllOrNothingPredictor.calls == 1 + n  # one warm-up call, then one per snapshot
    unknown = snaps == UNKNOWN
    occ, free = int((truths[unknown] == OCCUPIED).sum()), int((truths[unknown] == FREE).sum())
    rows = {(r["model"], r["level"]): r for r in res.rows}
    a, p = rows[("allornothing", "all")], rows[("prior", "all")]
    assert a["n_unseen_buildings"] > 0
    # sample 0: tp = occ, fp = free; sample 1: fn = occ
    assert a["iou_sample"] == pytest.approx(occ / (2 * occ + free))
    assert a["unseen_recall_any"] == 1.0 and a["unseen_recall_sample"] == 0.5
    assert a["diversity"] == 1.0  # the two samples differ on every unknown cell
    assert a["occupied_share_sample"] == 0.5
    assert a["occupied_share_truth"] == pytest.approx(occ / (occ + free))
    assert p["occupied_share_truth"] == a["occupied_share_truth"]
    # the mean (0.5 on unknown cells, not > 0.5) is the prior's map: the old columns agree
    for column in ("accuracy_unknown", "iou_occupied_unknown", "n_found"):
        assert a[column] == p[column]
    # the prior: deterministic, so no diversity; it never draws anything
    assert np.isnan(p["diversity"]) and p["iou_sample"] == 0.0 and p["n_drawn_unseen"] == 0
    assert p["unseen_recall_any"] == 0.0 and np.isnan(p["unseen_precision_sample"])
    # FID of the first sample: every unknown cell occupied, against the truths
    full = np.where(unknown, OCCUPIED, snaps).astype(np.uint8)
    assert a["fid"] == pytest.approx(fid.fid_of_maps(full, truths, block_means), rel=1e-6)
    prior_maps = np.where(unknown, FREE, snaps).astype(np.uint8)
    assert p["fid"] == pytest.approx(fid.fid_of_maps(prior_maps, truths, block_means), rel=1e-6)
    # the truth is featurised once per distinct map for both models, then each model's maps
    assert sum(images) == len({t.tobytes() for t in truths}) + 2 * n
    header = next(csv.reader(res.csv_path.open()))
    assert header == ["model", "level", "n_snapshots", *METRIC_COLUMNS, *FID_COLUMNS,
                      *SAMPLE_COLUMNS]
    md = res.markdown_path.read_text()
    assert "### FID of the first sample of each snapshot" in md
    assert "K = 2 sample(s)" in md and "### Diversity" in md
    diversity = md.split("### Diversity")[1].split("###")[0]
    assert "| prior | n/a | n/a | n/a |" in diversity
    assert "| allornothing | 1.000 | 1.000 | 1.000 |" in diversity  # at 35 %, 80 %, all


def test_fid_of_mean_and_one_sample(tiny_store, tmp_path, monkeypatch):
    """fid_of="mean" (the default) scores the thresholded mean; with K = 1 the per-sample IoU
    is the IoU and there is no diversity; no extra predict call for K = 1."""
    from genexplore.predictors import fid
    from genexplore.world.grid import FREE, UNKNOWN
    from tests.helpers.predictors import ALL_OR_NOTHING, AllOrNothingPredictor

    install_fake_plugins(monkeypatch, ALL_OR_NOTHING)
    res = evaluate(tiny_store, ["allornothing"], tmp_path / "e", levels=(0.5,), n_samples=2,
                   n_threads=1, figure=False, progress=False, fid_model=block_means)
    snaps, truths = _by_hand(tiny_store, (0.5,))
    prior_maps = np.where(snaps == UNKNOWN, FREE, snaps).astype(np.uint8)
    assert res.rows[0]["fid"] == pytest.approx(fid.fid_of_maps(prior_maps, truths, block_means),
                                               rel=1e-6)
    monkeypatch.setattr(AllOrNothingPredictor, "calls", 0)
    one = evaluate(tiny_store, ["allornothing"], tmp_path / "f", levels=(0.5,), n_threads=1,
                   figure=False, progress=False, fid=False)
    assert AllOrNothingPredictor.calls == 1 + len(snaps)
    row = one.rows[0]
    assert np.isnan(row["diversity"])
    assert row["iou_sample"] == row["iou_occupied_unknown"]
    assert row["unseen_recall_sample"] == row["unseen_recall_any"] == 1.0
    with pytest.raises(ValueError, match="fid_of must be one of mean, sample"):
        evaluate(tiny_store, ["prior"], tmp_path / "g", fid_of="first", progress=False)
