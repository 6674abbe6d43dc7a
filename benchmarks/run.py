"""Run every benchmark (``benchmarks/bench_*.py``), print one table and write it as JSON.

Each benchmark module defines ``run() -> list[dict]`` whose rows have the keys ``name``,
``value``, ``unit`` and optionally ``target`` (text), ``target_op`` (``"<="`` or ``">="``),
``target_value`` (a number in the row's unit) and ``note``.  A row with ``target_op`` and
``target_value`` is marked ``yes`` or ``NO`` in the ``met`` column.  Usage::

    python benchmarks/run.py                  # all
    python benchmarks/run.py lidar acbba      # the modules whose name contains one of the words
    python benchmarks/run.py --json out.json  # the JSON file where you want it
    python benchmarks/run.py --profile mission --setting prior   # one trial under cProfile

Every run writes its rows with the date, the git commit and the machine (CPU count, load
average) to ``benchmarks/results/<UTC timestamp>.json`` (or ``--json PATH``; ``--no-json``
writes none), so later runs can be compared with ``--compare OLD.json``, or with
``--compare-last`` (what ``make bench`` passes) against the newest file there that has the
rows just measured (``baseline.json`` counts as the oldest): each row's old and new value,
their ratio and whether it moved by more than :data:`CHANGE_FACTOR` the bad way ("worse") or
the good way ("better"), so a slowdown shows the day it lands.  Speed figures on a
shared machine are noisy: compare runs made at a similar load average.

``--profile mission`` runs one trial of the mission benchmark (:mod:`bench_mission`) under
cProfile (timed in CPU time of this process) and prints the top functions by cumulative and
by own time, then the per-part CPU
time of the trial (the Simulation's own timing of sense, predict, uncertainty update, tasks,
rewards, allocation, motion, path checks, metrics); ``--setting`` picks the trial (``prior``,
``lama``, ``default``, ``floor``) and ``--time-cap-s`` its length.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
OPS = {"<=": lambda v, t: v <= t, ">=": lambda v, t: v >= t}


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules[path.stem] = mod
    spec.loader.exec_module(mod)
    return mod


def target_met(row: dict) -> bool | None:
    """Whether the row meets its numeric target; None when it has none (or no number)."""
    op, target, value = row.get("target_op"), row.get("target_value"), row.get("value")
    if op is None or target is None or not isinstance(value, (int, float)):
        return None
    if op not in OPS:
        raise ValueError(f"row {row.get('name')!r}: target_op must be '<=' or '>=', got {op!r}")
    return bool(OPS[op](float(value), float(target)))


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(HERE), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True)
        dirty = subprocess.run(["git", "-C", str(HERE), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() + ("+dirty" if dirty else "")


def machine() -> dict:
    """The machine the figures come from: CPU count, load average, Python, platform."""
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {"cpu_count": os.cpu_count(), "load_avg": load, "python": platform.python_version(),
            "platform": platform.platform(), "omp_num_threads": os.environ.get("OMP_NUM_THREADS")}


def print_table(rows: list[dict]) -> None:
    header = ("bench", "name", "value", "unit", "target", "met", "note")

    def met(r: dict) -> str:
        m = target_met(r)
        return "" if m is None else ("yes" if m else "NO")

    table = [header] + [
        (
            str(r["bench"]),
            str(r["name"]),
            f"{r['value']:.4g}" if isinstance(r["value"], (int, float)) else str(r["value"]),
            str(r.get("unit", "")),
            str(r.get("target", "")),
            met(r),
            str(r.get("note", "")),
        )
        for r in rows
    ]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for i, row in enumerate(table):
        print("| " + " | ".join(c.ljust(w) for c, w in zip(row, widths)) + " |")
        if i == 0:
            print("|" + "|".join("-" * (w + 2) for w in widths) + "|")


def write_json(rows: list[dict], path: Path, started: dt.datetime, load_before: list | None) -> Path:
    info = machine()
    info["load_avg_before"] = load_before
    doc = {"date": started.isoformat(timespec="seconds"), "git_commit": _git_commit(), "machine": info,
           "rows": [{**r, "met": target_met(r)} for r in rows]}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, default=float) + "\n")
    os.replace(tmp, path)
    return path


#: Duration units: a row in one of these (alone or per something, ``ms/scan``) improves downwards.
_TIME_UNITS = ("ns", "us", "ms", "s", "min", "h")
#: A change by more than this factor is called better or worse (the machine's noise is tens of
#: percent between sessions, so smaller changes are not called).
CHANGE_FACTOR = 1.15


def better_direction(row: dict) -> str | None:
    """``"higher"`` or ``"lower"``: which way the row improves; None when it cannot be told.

    From the target's operator when the row has one (``>=``: higher, ``<=``: lower), else from
    the unit: a rate (``/s``, ``x`` real time) improves upwards, a duration (``ms``, ``s``,
    ``ms/scan``...) downwards."""
    op = row.get("target_op")
    if op == ">=":
        return "higher"
    if op == "<=":
        return "lower"
    unit = str(row.get("unit", "")).strip()
    if unit.endswith("/s") or unit == "x" or unit.startswith("x "):
        return "higher"
    if unit.split("/")[0].strip() in _TIME_UNITS:
        return "lower"
    return None


def compare_rows(old_rows: list[dict], new_rows: list[dict], factor: float = CHANGE_FACTOR) -> list[dict]:
    """Each new row beside the same row (same ``bench`` and ``name``) of an earlier run.

    Returns one dict per new row with a number: ``bench``, ``name``, ``unit``, ``old`` (None
    when the earlier run lacks the row or its value is not a number), ``new``, ``ratio``
    (new / old; None without an old value, nan when the old value is 0) and ``change``:
    ``"worse"`` or ``"better"`` when the value moved by more than ``factor`` in the row's bad
    or good direction (:func:`better_direction`), ``"changed"`` when it moved that much but
    the direction is unknown, ``"new"`` without an old value, else ``""``."""
    if factor < 1.0:
        raise ValueError(f"factor must be >= 1, got {factor}")
    old = {(r.get("bench"), r.get("name")): r for r in old_rows}
    out = []
    for r in new_rows:
        value = r.get("value")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            continue
        o = old.get((r.get("bench"), r.get("name")))
        o_value = None if o is None else o.get("value")
        if not isinstance(o_value, (int, float)) or isinstance(o_value, bool):
            out.append({"bench": r.get("bench"), "name": r.get("name"), "unit": r.get("unit", ""), "old": None,
                        "new": float(value), "ratio": None, "change": "new"})
            continue
        ratio = float(value) / float(o_value) if o_value else float("nan")
        change = ""
        if ratio == ratio and (ratio > factor or ratio < 1.0 / factor):
            direction = better_direction(r)
            if direction is None:
                change = "changed"
            else:
                up = ratio > 1.0
                change = "better" if up == (direction == "higher") else "worse"
        out.append({"bench": r.get("bench"), "name": r.get("name"), "unit": r.get("unit", ""),
                    "old": float(o_value), "new": float(value), "ratio": ratio, "change": change})
    return out


def _result_files(folder: Path) -> list[Path]:
    """The results files of ``folder``, oldest first: the timestamped ones by name (UTC
    ``YYYYmmddTHHMMSSZ.json`` sorts by time), after ``baseline.json`` if there is one."""
    stamped = sorted(p for p in folder.glob("*.json")
                     if len(p.stem) == 16 and p.stem[8] == "T" and p.stem.endswith("Z"))
    baseline = folder / "baseline.json"
    return ([baseline] if baseline.is_file() else []) + stamped


def latest_results(folder: Path, rows: list[dict], exclude: Path | None = None) -> Path | None:
    """The newest results file in ``folder`` (not ``exclude``) that has at least one of the
    rows (same ``bench`` and ``name``), so that a run of one benchmark compares with the last
    run that included it; None when there is none.  Unreadable files are skipped."""
    keys = {(r.get("bench"), r.get("name")) for r in rows}
    for path in reversed(_result_files(folder)):
        if exclude is not None and path.resolve() == exclude.resolve():
            continue
        try:
            old = json.loads(path.read_text())["rows"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if any((r.get("bench"), r.get("name")) in keys for r in old if isinstance(r, dict)):
            return path
    return None


def compare(rows: list[dict], old_path: Path) -> None:
    """Print each row beside the same row of an earlier JSON file: old, new, ratio, change."""
    doc = json.loads(old_path.read_text())
    info = doc.get("machine", {})
    load = info.get("load_avg_before") or info.get("load_avg")
    load_text = f", load {load[0]:.1f}" if load else ""
    print(f"\ncompared with {old_path} ({doc.get('date')}, commit {doc.get('git_commit')}{load_text}):")
    table = [("bench", "name", "old", "new", "unit", "new/old", "change")]
    for c in compare_rows(doc["rows"], rows):
        table.append((str(c["bench"]), str(c["name"]), "-" if c["old"] is None else f"{c['old']:.4g}",
                      f"{c['new']:.4g}", str(c["unit"]), "-" if c["ratio"] is None else f"{c['ratio']:.2f}",
                      c["change"]))
    widths = [max(len(t[i]) for t in table) for i in range(len(table[0]))]
    for i, t in enumerate(table):
        print("| " + " | ".join(x.ljust(w) for x, w in zip(t, widths)) + " |")
        if i == 0:
            print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    worse = [c for c in compare_rows(doc["rows"], rows) if c["change"] == "worse"]
    if worse:
        print(f"{len(worse)} row(s) worse by more than {CHANGE_FACTOR:g}x: "
              + "; ".join(f"{c['bench']}: {c['name']}" for c in worse))


def run_benchmarks(words: list[str]) -> list[dict]:
    modules = sorted(HERE.glob("bench_*.py"))
    if words:
        modules = [m for m in modules if any(word in m.stem for word in words)]
    rows: list[dict] = []
    for path in modules:
        mod = _load(path)
        t0 = time.perf_counter()
        print(f"# running {path.stem} ...", file=sys.stderr, flush=True)
        for row in mod.run():
            row.setdefault("bench", path.stem.removeprefix("bench_"))
            rows.append(row)
        print(f"# {path.stem} took {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    return rows


def profile_mission(setting: str, time_cap_s: float, top: int) -> int:
    """One trial of :mod:`bench_mission` under cProfile: top functions and per-part CPU time."""
    import cProfile
    import pstats

    bench = _load(HERE / "bench_mission.py")
    trial = bench.prepare(setting)
    trial(min(time_cap_s, 5.0))  # imports, numba caches, model warm-up outside the profile
    prof = cProfile.Profile(time.process_time)  # CPU time: the machine is shared
    prof.enable()
    res = trial(time_cap_s)
    prof.disable()
    stats = pstats.Stats(prof)
    stats.strip_dirs()
    print(f"# {setting} trial: {res['sim_s']:.0f} s simulated in {res['wall_s']:.2f} s wall, {res['cpu_s']:.2f} s CPU "
          f"(under cProfile); load average {os.getloadavg()[0]:.2f}")
    for key, label in (("cumulative", "cumulative time"), ("tottime", "own time")):
        print(f"\n## top {top} functions by {label}")
        stats.sort_stats(key).print_stats(top)
    print("## per-part CPU time of the trial (s, the Simulation's own timing)")
    timing = res["timing"]
    parts = {k: v for k, v in timing.items() if k not in ("wall", "cpu")}
    for k, v in sorted(parts.items(), key=lambda kv: -kv[1]):
        print(f"  {k:<12} {v:8.3f}")
    print(f"  {'(sum)':<12} {sum(parts.values()):8.3f}   trial CPU {timing['cpu']:.3f}")
    return 0


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("words", nargs="*", help="run only the modules whose name contains one of these")
    ap.add_argument("--json", type=Path, default=None, help="where to write the JSON (default benchmarks/results/)")
    ap.add_argument("--no-json", action="store_true", help="write no JSON file")
    ap.add_argument("--compare", type=Path, default=None, help="an earlier JSON file to compare with")
    ap.add_argument("--compare-last", action="store_true",
                    help="compare with the newest results file of benchmarks/results/ that has these rows")
    ap.add_argument("--profile", choices=("mission",), default=None, help="profile one trial instead")
    ap.add_argument("--setting", default="prior", help="the trial to profile: prior, lama, default, floor")
    ap.add_argument("--time-cap-s", type=float, default=400.0, help="simulated seconds of the profiled trial")
    ap.add_argument("--top", type=int, default=25, help="functions listed per profile table")
    args = ap.parse_args(argv)
    from genexplore.core.parallel import steady_heap

    steady_heap()  # the heap setting the CLI runs with, so the figures are the CLI's
    if args.profile == "mission":
        return profile_mission(args.setting, args.time_cap_s, args.top)
    started = dt.datetime.now(dt.timezone.utc)
    try:
        load_before = list(os.getloadavg())
    except OSError:
        load_before = None
    rows = run_benchmarks(args.words)
    if not rows:
        print("no benchmarks found")
        return 1
    print_table(rows)
    written = None
    if not args.no_json:
        path = args.json or HERE / "results" / f"{started.strftime('%Y%m%dT%H%M%SZ')}.json"
        written = write_json(rows, path, started, load_before)
        print(f"\nwrote {written}")
    old_path = args.compare
    if old_path is None and args.compare_last:
        old_path = latest_results(HERE / "results", rows, exclude=written)
        if old_path is None:
            print("\nno earlier results file in benchmarks/results/ has these rows: nothing to compare")
    if old_path is not None:
        compare(rows, old_path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
