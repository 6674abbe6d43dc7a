"""``make bench``'s comparison with the last results file (benchmarks/run.py), and the limit
table's FLOP arithmetic (benchmarks/limits.py); pure functions, no timings asserted."""

import json
import math
from pathlib import Path

import pytest

from tests.helpers.benchmarks import load_benchmark

_load = load_benchmark


run = _load("run")


def _row(name, value, unit="ms", bench="a", **kw):
    return {"bench": bench, "name": name, "value": value, "unit": unit, **kw}


def test_better_direction_from_target_then_unit():
    assert run.better_direction(_row("t", 1.0, "x real time", target_op=">=")) == "higher"
    assert run.better_direction(_row("t", 1.0, "ms/scan", target_op="<=")) == "lower"
    assert run.better_direction(_row("t", 1.0, "snapshots/s")) == "higher"
    assert run.better_direction(_row("t", 1.0, "x real time")) == "higher"
    assert run.better_direction(_row("t", 1.0, "ms/point")) == "lower"
    assert run.better_direction(_row("t", 1.0, "s")) == "lower"
    assert run.better_direction(_row("t", 1.0, "MiB")) is None
    assert run.better_direction(_row("t", 1.0, "GFLOP")) is None


def test_compare_rows_old_new_ratio_and_change():
    old = [_row("scan", 0.10, "ms"), _row("rate", 200.0, "snapshots/s"), _row("same", 10.0, "ms"),
           _row("mem", 500.0, "MiB"), _row("gone", 1.0, "ms"), _row("scan", 9.0, "ms", bench="b"),
           _row("text", "n/a", "ms")]
    new = [_row("scan", 0.13, "ms"), _row("rate", 300.0, "snapshots/s"), _row("same", 10.5, "ms"),
           _row("mem", 700.0, "MiB"), _row("fresh", 2.0, "ms"), _row("text", 3.0, "ms"),
           _row("label", "n/a", "")]
    out = {(c["bench"], c["name"]): c for c in run.compare_rows(old, new)}
    assert set(out) == {("a", "scan"), ("a", "rate"), ("a", "same"), ("a", "mem"), ("a", "fresh"), ("a", "text")}
    scan = out[("a", "scan")]
    assert (scan["old"], scan["new"], scan["change"]) == (0.10, 0.13, "worse")  # same bench only, not b's 9.0
    assert scan["ratio"] == pytest.approx(1.3)
    assert out[("a", "rate")]["change"] == "better" and out[("a", "rate")]["ratio"] == pytest.approx(1.5)
    assert out[("a", "same")]["change"] == ""  # 5 % is within the noise factor
    assert out[("a", "mem")]["change"] == "changed"  # direction unknown
    for key in (("a", "fresh"), ("a", "text")):  # no old number
        assert out[key]["old"] is None and out[key]["ratio"] is None and out[key]["change"] == "new"


def test_compare_rows_slower_rate_and_zero_old():
    out = run.compare_rows([_row("r", 100.0, "x real time", target_op=">="), _row("z", 0.0, "ms")],
                           [_row("r", 50.0, "x real time", target_op=">="), _row("z", 1.0, "ms")])
    assert out[0]["change"] == "worse" and out[0]["ratio"] == pytest.approx(0.5)
    assert math.isnan(out[1]["ratio"]) and out[1]["change"] == ""
    assert run.compare_rows([_row("r", 1.0)], [_row("r", 1.4)], factor=1.5)[0]["change"] == ""
    with pytest.raises(ValueError, match="factor"):
        run.compare_rows([], [], factor=0.5)


def _write(path: Path, rows) -> Path:
    path.write_text(json.dumps({"date": "d", "git_commit": "c", "machine": {}, "rows": rows}))
    return path


def test_latest_results_newest_file_with_the_rows(tmp_path):
    assert run.latest_results(tmp_path, [_row("x", 1.0)]) is None
    base = _write(tmp_path / "baseline.json", [_row("x", 1.0)])
    assert run.latest_results(tmp_path, [_row("x", 1.0)]) == base
    older = _write(tmp_path / "20261201T000000Z.json", [_row("x", 1.0)])
    newer_other = _write(tmp_path / "20261202T000000Z.json", [_row("y", 1.0, bench="mission")])
    (tmp_path / "20261203T000000Z.json").write_text("{broken")  # skipped
    _write(tmp_path / "notes.json", [_row("x", 1.0)])  # not a results file name
    assert run.latest_results(tmp_path, [_row("x", 2.0)]) == older
    assert run.latest_results(tmp_path, [_row("y", 2.0, bench="mission")]) == newer_other
    current = _write(tmp_path / "20261204T000000Z.json", [_row("x", 3.0)])
    assert run.latest_results(tmp_path, [_row("x", 3.0)], exclude=current) == older
    assert run.latest_results(tmp_path, [_row("x", 3.0)]) == current


def test_compare_prints_each_row(tmp_path, capsys):
    old = _write(tmp_path / "20261201T000000Z.json", [_row("scan", 0.1), _row("rate", 100.0, "M/s")])
    run.compare([_row("scan", 0.2), _row("rate", 100.0, "M/s")], old)
    out = capsys.readouterr().out
    assert str(old) in out
    scan_line = next(line for line in out.splitlines() if "| scan" in line)
    assert "0.1" in scan_line and "0.2" in scan_line and "2.00" in scan_line and "worse" in scan_line
    assert "1 row(s) worse" in out


def test_fft_flops_by_hand():
    limits = _load("limits")
    assert limits.fft_flops(1, 256) == 2.5 * 256 * 8
    assert limits.fft_flops(48, 16 * 16) == 48 * 2.5 * 256 * 8
    assert limits.fft_flops(3, 1) == 0
    assert limits.conv_flops(2, 16, 7, 128, 128) == 2 * 2 * 16 * 49 * 128 * 128
    assert limits.fraction(5.0, 10.0) == 0.5 and math.isnan(limits.fraction(1.0, 0.0))


def test_fft_formulas_match_torch_flop_counter_hook():
    torch = pytest.importorskip("torch")
    limits = _load("limits")
    x = torch.randn(2, 3, 16, 16)
    total, per_op = limits.count_flops(lambda: torch.fft.irfft2(torch.fft.rfft2(x), s=(16, 16)))
    assert total == 2 * limits.fft_flops(6, 256)
    assert any("fft_r2c" in k for k in per_op) and any("fft_c2r" in k for k in per_op)
    conv = torch.nn.Conv2d(4, 8, 3, padding=1, bias=False)
    total, _ = limits.count_flops(lambda: conv(torch.randn(1, 4, 10, 10)))
    assert total == limits.conv_flops(4, 8, 3, 10, 10)
