"""The trainer's log.csv: averaged rows, a header kept across resumes, rows cut back to a step."""

import csv

import numpy as np
import pytest

from genexplore.predictors.train_log import TrainLog, recent_mean_loss, truncate


def _rows(path):
    return list(csv.reader(path.open(newline="")))


def test_a_row_averages_the_steps_since_the_last_one(tmp_path):
    path = tmp_path / "log.csv"
    log = TrainLog(path, batch_size=4, started=10.0)
    log.add(1.0, {"bce": 0.5})
    log.add(3.0, {"bce": 1.5})
    row = log.write(2, 0.1, elapsed_s=7.12345, now=12.0)
    assert row == {"step": 2, "lr": 0.1, "elapsed_s": 7.123, "samples_per_s": 4.0,
                   "loss": 2.0, "bce": 1.0}  # 2 steps x 4 samples in 2 s
    log.add(5.0, {"bce": 2.0})
    log.write(3, 0.2, elapsed_s=8.0, now=13.0)
    assert _rows(path) == [["step", "loss", "lr", "elapsed_s", "samples_per_s", "bce"],
                           ["2", "2.0", "0.1", "7.123", "4.0", "1.0"],
                           ["3", "5.0", "0.2", "8.0", "4.0", "2.0"]]
    assert log.final_loss == pytest.approx(3.0)
    assert recent_mean_loss(path, n_steps=1) == 5.0 and recent_mean_loss(path) == 3.5


def test_a_resumed_log_keeps_its_header(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("step,loss,lr,elapsed_s,samples_per_s,bce\n1,1.0,0.1,1.0,4.0,0.5\n")
    log = TrainLog(path, batch_size=4, started=0.0)
    log.add(2.0, {"other": 9.0})  # not in the header: left out; bce: empty
    log.write(2, 0.1, elapsed_s=2.0, now=1.0)
    assert _rows(path)[-1] == ["2", "2.0", "0.1", "2.0", "4.0", ""]
    assert np.isnan(TrainLog(tmp_path / "new.csv", 4, 0.0).final_loss)


def test_truncate_drops_rows_past_the_step_and_rows_cut_short(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("step,loss\n1,1.0\n2,2.0\n3,3.0\n4,4")
    truncate(path, 3)
    assert _rows(path) == [["step", "loss"], ["1", "1.0"], ["2", "2.0"], ["3", "3.0"]]
    path.write_text("step,loss\n1,1.0\n2,2.0\n3")  # the last row cut short by a kill
    truncate(path, 3)
    assert _rows(path) == [["step", "loss"], ["1", "1.0"], ["2", "2.0"]]
    truncate(tmp_path / "missing.csv", 3)  # no log yet: nothing to do
    assert not (tmp_path / "missing.csv").exists()
