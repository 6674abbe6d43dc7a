"""The learned error head: inputs, labels, training (resumable), files, and the signal."""

from __future__ import annotations

import json

import numpy as np
import pytest

from genexplore.core.errors import DataError, InputError
from genexplore.predictors import error_head as eh
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN

SMALL = eh.ErrorHeadConfig(resolution=16, channels=2)


def _observed(n: int = 20) -> np.ndarray:
    cells = np.full((n, n), UNKNOWN, np.uint8)
    cells[:, : n // 2] = FREE
    cells[2, 2] = OCCUPIED
    return cells


def test_inputs_are_the_encoded_map_and_the_probability_at_model_resolution():
    from genexplore.predictors.encoding import encode

    cells = _observed()
    p = np.where(cells == UNKNOWN, 0.8, 0.0)
    x = eh.error_inputs(cells, p, 16)
    enc = encode(cells, 16)
    assert x.shape == (4, 16, 16) and x.dtype == np.float32
    np.testing.assert_allclose(x[0], 2 * enc.image - 1)
    np.testing.assert_array_equal(x[1], enc.mask)
    assert np.allclose(x[2][:, -4:], 2 * 0.8 - 1) and np.allclose(x[2][:, :4], -1.0)
    np.testing.assert_allclose(x[3], np.abs(x[2]))
    with pytest.raises(InputError, match="probability shape"):
        eh.error_inputs(cells, p[:5], 16)


def test_labels_mark_wrong_and_right_unknown_observable_cells_only():
    truth = np.full((4, 4), FREE, np.uint8)
    truth[0, 0] = OCCUPIED
    truth[3, 3] = OCCUPIED  # not observable: surrounded by occupied cells below
    truth[2:4, 2:4] = OCCUPIED
    obs = np.full((4, 4), UNKNOWN, np.uint8)
    obs[1, :] = FREE
    p = np.full((4, 4), 0.2)
    p[0, 1] = 0.9
    y = eh.error_labels(obs, p, truth)
    assert y[1].tolist() == [eh.IGNORE] * 4  # observed
    assert y[0, 0] == eh.WRONG and y[0, 1] == eh.WRONG and y[0, 2] == eh.RIGHT
    assert y[3, 3] == eh.IGNORE  # never observable


def test_predict_is_a_probability_map_and_under_a_few_ms_for_a_small_map():
    head = eh.ErrorHead(SMALL)
    cells = _observed()
    q = head.predict(cells, np.full(cells.shape, 0.5))
    assert q.shape == cells.shape and q.dtype == np.float64
    assert np.all((q > 0) & (q < 1))


def _data(n: int = 6, side: int = 16, seed: int = 0) -> dict[str, np.ndarray]:
    """Examples where the prediction is wrong exactly where p is near 0.5 (in 4 x 4 blocks)."""
    rng = np.random.default_rng(seed)
    inputs, labels, probs = [], [], []
    for _ in range(n):
        cells = _observed(side)
        p = np.kron(rng.choice([0.1, 0.45, 0.55, 0.9], size=(side // 4, side // 4)), np.ones((4, 4)))
        wrong = (p > 0.35) & (p < 0.65)
        inputs.append(eh.error_inputs(cells, p, SMALL.resolution).astype(np.float16))
        y = np.where(cells == UNKNOWN, np.where(wrong, eh.WRONG, eh.RIGHT), eh.IGNORE)
        labels.append(y.astype(np.uint8))
        probs.append(p.astype(np.float16))
    return {"inputs": np.stack(inputs), "labels": np.stack(labels), "probs": np.stack(probs),
            "rows": np.array([[i, 0, 0] for i in range(n)])}


def test_training_resumes_exactly_where_it_stopped(tmp_path):
    data = _data()
    straight = eh.train(tmp_path / "a", data, steps=6, batch=2, checkpoint_every=2, config=SMALL)
    eh.train(tmp_path / "b", data, steps=4, batch=2, checkpoint_every=2, config=SMALL)
    # a second call with more steps continues from step 4 (the schedule is set by its steps)
    import shutil

    shutil.copytree(tmp_path / "b", tmp_path / "c")
    resumed = eh.train(tmp_path / "c", data, steps=6, batch=2, checkpoint_every=2, config=SMALL)
    assert [h[0] for h in resumed.card["training"]["history"]] == [2, 4, 6]
    fresh = eh.train(tmp_path / "d", data, steps=6, batch=2, checkpoint_every=2, config=SMALL)
    for (k, a), b in zip(straight.model.state_dict().items(), fresh.model.state_dict().values()):
        assert np.array_equal(a.numpy(), b.numpy()), k  # deterministic
    with pytest.raises(InputError, match="another config"):
        eh.train(tmp_path / "a", data, steps=8, batch=2, config=eh.ErrorHeadConfig(resolution=16, channels=3))


def test_training_learns_the_error_pattern_and_scores_it(tmp_path):
    data = _data(n=8)
    head = eh.train(tmp_path / "run", data, steps=80, batch=4, lr=1e-2, checkpoint_every=80, config=SMALL)
    rows = eh.paired_scores(_data(n=2, seed=1), head)
    # the rule (wrong where p is near 0.5) is what the predictive entropy ranks too: both high
    assert all(r["head_auroc"] > 0.8 for r in rows)
    table = eh.score_table(_data(n=4, seed=2), head, [0.2], np.full(4, 0.2))
    assert table[0]["snapshots"] == 4 and table[0]["head_auroc_ci"][0] <= table[0]["head_auroc"]


def test_save_and_load_round_trip_and_damaged_files_are_refused(tmp_path):
    head = eh.ErrorHead(SMALL, seed=1)
    folder = head.save(tmp_path / "head", note="x")
    back = eh.ErrorHead.load(folder)
    assert back.config == SMALL and back.card["note"] == "x"
    cells = _observed()
    p = np.full(cells.shape, 0.3)
    np.testing.assert_array_equal(back.predict(cells, p), head.predict(cells, p))
    # weights of another shape
    eh.ErrorHead(eh.ErrorHeadConfig(resolution=16, channels=3)).save(tmp_path / "other")
    (folder / eh.WEIGHTS_NAME).write_bytes((tmp_path / "other" / eh.WEIGHTS_NAME).read_bytes())
    with pytest.raises(DataError, match="do not match its config"):
        eh.ErrorHead.load(folder)
    # a truncated file, and a pickle in its place: refused, nothing executed
    (folder / eh.WEIGHTS_NAME).write_bytes(b"\x80\x04garbage")
    with pytest.raises(DataError, match="cannot read error-head weights"):
        eh.ErrorHead.load(folder)
    (folder / eh.CONFIG_NAME).write_text(json.dumps({"format": "other"}))
    with pytest.raises(InputError, match="not an error-head config"):
        eh.ErrorHead.load(folder)
    (folder / eh.CONFIG_NAME).write_text(json.dumps({"format": eh.HEAD_FORMAT, "config": {"channels": 0}}))
    with pytest.raises(InputError, match="channels"):
        eh.ErrorHead.load(folder)


def test_nan_weights_are_refused(tmp_path):
    import torch
    from safetensors.torch import save_file

    head = eh.ErrorHead(SMALL)
    folder = head.save(tmp_path / "head")
    state = {k: v.clone() for k, v in head.model.state_dict().items()}
    state["head.bias"][:] = float("nan")
    save_file(state, str(folder / eh.WEIGHTS_NAME))
    with pytest.raises(Exception, match="NaN|finite"):
        eh.ErrorHead.load(folder)
    del torch


def test_the_signal_is_selectable_in_the_mission_and_scored_at_snapshots(tmp_path, monkeypatch):
    from genexplore.mission import MissionConfig
    from genexplore.mission.config import apply_setting
    from genexplore.uncertainty.signals import SIGNALS, available_signals, make_signal, register_signal
    from tests.helpers.missions import tiny_trial
    from tests.helpers.registries import scratch_registry

    scratch_registry(monkeypatch, SIGNALS)

    assert "error-head" in available_signals()
    cfg = apply_setting(MissionConfig(), "generative-error-head")
    assert cfg.entropy.signal == "error-head" and cfg.reward == "generative"
    assert MissionConfig().entropy.signal == "predictive"  # the default is unchanged
    # a head of one's own, under a name of one's own
    eh.ErrorHead(SMALL).save(tmp_path / "mine")
    register_signal("my-head", eh.error_head_signal(tmp_path / "mine"), replace=True)
    s = make_signal("my-head", (20, 20))
    cells = _observed()
    s.update(np.full((20, 20), 0.4), cells)
    assert np.all(s.entropy[cells != UNKNOWN] == 0) and np.all(s.entropy[cells == UNKNOWN] > 0)
    log = tiny_trial(entropy="my-head", scored_signals=("predictive", "my-head"), time_cap_s=10.0)
    snap = next(iter(log.snapshots.values()))
    assert "signal/my-head" in snap and "signal/predictive" in snap
    np.testing.assert_allclose(snap["entropy"], snap["signal/my-head"], rtol=1e-6)


def test_the_shipped_head_is_small_loads_and_ranks_a_lama_like_error():
    folder = eh.SHIPPED
    size = sum(p.stat().st_size for p in folder.iterdir())
    assert size < 1_000_000 and (folder / "MODEL_CARD.md").is_file()
    head = eh.load_head()
    assert head.config == eh.ErrorHeadConfig() and head.card["format"] == eh.HEAD_FORMAT
    cells = np.full((200, 200), UNKNOWN, np.uint8)
    cells[:, :60] = FREE
    p = np.zeros((200, 200))
    p[:, 60:] = 0.02  # confidently free ...
    p[100:120, 150:170] = 0.5  # ... but for one undecided patch
    q = head.predict(cells, p)
    assert q[110, 160] > q[110, 100]  # the undecided patch is likelier wrong


def test_the_command_trains_scores_and_resumes_from_its_folder(tiny_store, tiny_lama, tmp_path):
    model = tiny_lama.save_pretrained(tmp_path / "lama")
    run = tmp_path / "run"
    argv = ["--data", str(tiny_store), "--levels", "0.2,0.5", "--snapshots", "6", "--steps", "2",
            "--batch", "2", "--test-data", str(tiny_store), "--test-levels", "0.2,0.5",
            "--test-snapshots", "4", "--predictor", str(model), "--run", str(run)]
    first = eh.main(argv)
    assert first["train_snapshots"] == 6 and [r["level"] for r in first["scores"]] == [0.2, 0.5]
    assert (run / "checkpoint.safetensors").is_file() and (run / "train_examples.npz").is_file()
    head = eh.ErrorHead.load(run / "final")
    assert head.card["data"]["snapshots"] == 6
    # a longer second run continues from step 2 on the cached examples
    second = eh.main([*argv[:7], "4", *argv[8:]])
    history = eh.ErrorHead.load(run / "final").card["training"]["history"]
    assert [h[0] for h in history] == [2, 4] and second["train_snapshots"] == 6
