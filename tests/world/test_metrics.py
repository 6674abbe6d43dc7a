import math

import numpy as np
import pytest

from genexplore.core.errors import InputError
from genexplore.world.grid import CellState, OccupancyGrid, observable_mask
from genexplore.world.metrics import (
    accuracy,
    exploration_metrics,
    observed_only_accuracy,
    pool_prediction_metrics,
    predicted_occupied,
    prediction_metrics,
)

U, F, O = CellState.UNKNOWN, CellState.FREE, CellState.OCCUPIED


def _a(rows):
    return np.array(rows, dtype=np.uint8)


def test_predicted_map_keeps_observed_cells():
    obs = _a([[U, F, O]])
    pred = np.array([[0.9, 0.9, 0.1]])
    assert predicted_occupied(pred, obs).tolist() == [[True, False, True]]
    # a sample stack is a majority vote; exactly 0.5 counts as free
    stack = np.array([[[1.0, 0, 0]], [[0.0, 0, 0]]])
    assert predicted_occupied(stack, obs).tolist() == [[False, False, True]]
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        predicted_occupied(np.full((1, 3), 2.0), obs)


def test_accuracy_and_observed_only_accuracy_known_answers():
    truth = _a([[F, F, O, O], [F, F, F, O]])
    obs = _a([[F, U, O, U], [U, U, F, U]])
    pred = np.array([[0.0, 0.2, 1.0, 0.3], [0.8, 0.1, 0.0, 0.9]])
    occ = predicted_occupied(pred, obs)
    # predicted occupied: (0,2) from obs, (1,0) 0.8, (1,3) 0.9 -> wrong only at (0,3) and (1,0)
    assert accuracy(occ, truth) == pytest.approx(6 / 8)
    within = np.zeros((2, 4), bool)
    within[0] = True
    assert accuracy(occ, truth, within) == pytest.approx(3 / 4)
    # observed only: 3 known correct + 5 unknown * 0.5 = 5.5 of 8
    assert observed_only_accuracy(obs, truth) == pytest.approx(5.5 / 8)
    assert observed_only_accuracy(obs, truth, within) == pytest.approx((2 + 1.0) / 4)
    assert math.isnan(accuracy(occ, truth, np.zeros((2, 4), bool)))


def test_exploration_metrics_on_a_small_map():
    truth = np.full((6, 6), F, dtype=np.uint8)
    truth[2:5, 2:5] = O  # a 3x3 building: its centre cell is not observable
    observable = observable_mask(truth)
    assert observable.sum() == 35
    obs = np.zeros((6, 6), np.uint8)
    obs[:, :3] = truth[:, :3]  # left half known (18 cells, all observable)
    m = exploration_metrics(obs, truth, observable)
    assert m["explored"] == pytest.approx(18 / 35)
    assert m["known_all"] == pytest.approx(18 / 36)
    assert m["obs_acc_observable"] == pytest.approx((18 + 0.5 * 17) / 35)
    assert m["obs_acc_all"] == pytest.approx((18 + 0.5 * 18) / 36)
    assert math.isnan(m["pred_acc_all"]) and math.isnan(m["pred_acc_observable"])
    # a perfect prediction is 100 % everywhere; an all-free one misses the 6 unknown building cells
    perfect = (truth == O).astype(float)
    m = exploration_metrics(OccupancyGrid(obs), OccupancyGrid(truth), observable, perfect)
    assert m["pred_acc_all"] == 1.0 and m["pred_acc_observable"] == 1.0
    m = exploration_metrics(obs, truth, observable, np.zeros((6, 6)))
    assert m["pred_acc_all"] == pytest.approx(30 / 36)
    assert m["pred_acc_observable"] == pytest.approx(30 / 35)  # the hidden centre is excluded


def test_prediction_metrics_known_answer():
    truth = np.full((4, 8), F, dtype=np.uint8)
    truth[0:2, 0:2] = O  # building 1: partly observed
    truth[0:2, 5:8] = O  # building 2: never observed, 6 cells
    truth[3, 6:8] = O  # building 3: never observed, 2 cells
    obs = np.zeros((4, 8), np.uint8)
    obs[:, 0:3] = truth[:, 0:3]  # columns 0..2 known
    pred = np.zeros((4, 8))
    pred[0:2, 5:7] = 1.0  # 4 of building 2's 6 cells -> found
    pred[3, 6] = 1.0  # 1 of building 3's 2 cells -> not found (needs > 50 %)
    pred[2, 4] = 1.0  # a false positive
    m = prediction_metrics(pred, obs, truth)
    # unknown cells: 20; truth occupied among them 8; predicted 6, of which 5 right
    assert m["n_unknown"] == 20
    assert (m["tp_unknown"], m["fp_unknown"], m["fn_unknown"], m["tn_unknown"]) == (5, 1, 3, 11)
    assert m["accuracy_unknown"] == pytest.approx(16 / 20)
    assert m["iou_occupied_unknown"] == pytest.approx(5 / 9)
    assert m["f1_occupied_unknown"] == pytest.approx(10 / 14)
    # all cells: the 4 observed occupied cells are added as true positives
    assert (m["tp_all"], m["fp_all"], m["fn_all"], m["tn_all"]) == (9, 1, 3, 19)
    assert m["accuracy_all"] == pytest.approx(28 / 32)
    assert m["iou_occupied_all"] == pytest.approx(9 / 13)
    assert m["f1_occupied_all"] == pytest.approx(18 / 22)
    assert m["n_unseen_buildings"] == 2 and m["n_found"] == 1
    assert m["unseen_building_recall"] == 0.5
    # explicit labels give the same buildings; a label covering an observed cell is "seen"
    labels = np.zeros((4, 8), np.int64)
    labels[0:2, 0:2], labels[0:2, 5:8], labels[3, 6:8] = 1, 2, 3
    assert prediction_metrics(pred, obs, truth, labels)["n_found"] == 1
    labels[3, 6:8] = 0
    labels[3, 1:3] = 7  # building 7 sits under observed cells
    lm = prediction_metrics(pred, obs, truth, labels)
    assert lm["n_unseen_buildings"] == 1 and lm["n_found"] == 1


def test_completion_recall_and_ceiling_known_answer():
    truth = np.full((4, 8), F, dtype=np.uint8)
    truth[0:2, 1:5] = O  # building 1: 8 cells, columns 1..2 observed, 4 unknown
    truth[3, 6:8] = O  # building 2: 2 cells, never observed
    obs = np.zeros((4, 8), np.uint8)
    obs[:, 0:3] = truth[:, 0:3]
    pred = np.zeros((4, 8))
    pred[0:2, 3] = 1.0  # 2 of building 1's 4 unknown cells
    pred[3, 6:8] = 1.0  # the unseen building: not part of completion
    m = prediction_metrics(pred, obs, truth)
    # 6 occupied unknown cells, 4 of them in the partly seen building 1
    assert m["n_partly_seen_unknown"] == 4 and m["tp_partly_seen"] == 2
    assert m["completion_recall"] == pytest.approx(2 / 4)
    assert m["completion_ceiling"] == pytest.approx(4 / 6)
    # the ceiling is the IoU of exact completion alone, and does not depend on the model
    exact = np.zeros((4, 8))
    exact[0:2, 1:5] = 1.0
    e = prediction_metrics(exact, obs, truth)
    assert e["iou_occupied_unknown"] == pytest.approx(e["completion_ceiling"]) == pytest.approx(4 / 6)
    assert e["completion_recall"] == 1.0
    pooled = pool_prediction_metrics([m, e])
    assert pooled["completion_recall"] == pytest.approx(6 / 8)
    assert pooled["completion_ceiling"] == pytest.approx(8 / 12)
    # with generator labels: an occupied cell outside every building (label 0) is not part of
    # a partly seen building even when it is 8-adjacent to an observed one
    labels = np.zeros((4, 8), np.int64)
    labels[0:2, 1:3] = 1  # building 1 = only its observed part and ...
    labels[0:2, 3] = 1  # ... column 3; column 4 is occupied but unlabelled
    lm = prediction_metrics(pred, obs, truth, labels)
    assert lm["n_partly_seen_unknown"] == 2 and lm["tp_partly_seen"] == 2
    assert lm["completion_recall"] == 1.0
    assert lm["completion_ceiling"] == pytest.approx(2 / 6)


def test_prediction_metrics_degenerate_cases_are_nan_not_errors():
    truth = np.full((3, 3), F, dtype=np.uint8)
    obs = truth.copy()  # everything observed, nothing occupied
    m = prediction_metrics(np.zeros((3, 3)), obs, truth)
    assert m["n_unknown"] == 0 and math.isnan(m["accuracy_unknown"])
    assert math.isnan(m["iou_occupied_all"]) and math.isnan(m["unseen_building_recall"])
    assert math.isnan(m["completion_recall"]) and math.isnan(m["completion_ceiling"])
    assert m["accuracy_all"] == 1.0
    with pytest.raises(ValueError, match="labels"):
        prediction_metrics(np.zeros((3, 3)), obs, truth, np.full((3, 3), -1))


def test_pooling_sums_counts():
    truth = np.full((4, 8), F, dtype=np.uint8)
    truth[0:2, 5:8] = O
    obs = np.zeros((4, 8), np.uint8)
    good = prediction_metrics((truth == O).astype(float), obs, truth)
    bad = prediction_metrics(np.zeros((4, 8)), obs, truth)
    pooled = pool_prediction_metrics([good, bad])
    assert pooled["n_snapshots"] == 2
    assert pooled["tp_unknown"] == 6 and pooled["fn_unknown"] == 6
    assert pooled["iou_occupied_unknown"] == pytest.approx(0.5)
    assert pooled["n_unseen_buildings"] == 2 and pooled["unseen_building_recall"] == 0.5


def test_exploration_metrics_equal_the_separate_metrics():
    """The one-pass counts give the very floats of coverage, observed-only accuracy and
    accuracy, over all cells and over the cells ``inside`` a world."""
    from genexplore.world.grid import coverage
    from genexplore.world.metrics import accuracy

    rng = np.random.default_rng(1)
    for i in range(40):
        h, w = (int(v) for v in rng.integers(1, 30, 2))
        obs = rng.integers(0, 3, (h, w)).astype(np.uint8)
        truth = rng.integers(0, 3, (h, w)).astype(np.uint8)
        observable = rng.random((h, w)) < 0.6
        pred = rng.random((h, w)).astype(np.float32)
        inside = rng.random((h, w)) < 0.7 if i % 2 else None
        m = exploration_metrics(obs, truth, observable, pred, inside=inside)
        within = inside if inside is not None else np.ones((h, w), dtype=bool)
        occ = predicted_occupied(pred, obs)
        assert m["explored"] == coverage(obs, observable)
        assert m["obs_acc_observable"] == observed_only_accuracy(obs, truth, observable)
        assert m["obs_acc_all"] == observed_only_accuracy(obs, truth, within)
        assert m["pred_acc_observable"] == accuracy(occ, truth, observable)
        assert m["pred_acc_all"] == accuracy(occ, truth, within)
        assert m["known_all"] == np.count_nonzero((obs != 0) & within) / max(int(within.sum()), 1)
    with pytest.raises(InputError):
        exploration_metrics(obs, truth, observable, np.full((h, w), 1.5))
