"""The default trial, first and warm: one 400 s trial of ``MissionConfig(reward="generative",
predictor="lama")`` on town seed 3, run twice in one fresh process.

The first run pays what a process pays once (the TorchScript trace, the first call of every
numba kernel, read from its on-disk cache, and of every oneDNN primitive, lazy imports such as
``scipy.stats``); the second is the warm figure.  Both are given as real-time factors by CPU
time (``time.process_time``) and by wall clock, with the CPU seconds of each part of the
mission loop.  The imports and the checkpoint load before the first trial are not counted
(``benchmarks/cold_start.py`` times those).  The heap is set as the CLI sets it
(:func:`genexplore.core.parallel.steady_heap`) unless ``--plain-heap``; the system CPU time of
the process is printed too, since that is what the heap setting changes.

    OMP_NUM_THREADS=1 python benchmarks/default_trial.py [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument("--plain-heap", action="store_true",
                    help="leave glibc's heap thresholds at their defaults (no steady_heap)")
    args = ap.parse_args()

    if not args.plain_heap:
        from genexplore.core.parallel import steady_heap

        steady_heap()  # as the CLI runs
    import numpy as np
    import torch

    from genexplore.mission import MissionConfig, run_trial
    from genexplore.predictors import load_predictor
    from genexplore.world.town import town_from_seed

    torch.set_num_threads(1)
    town = town_from_seed(3)
    predictor = load_predictor("lama")
    cfg = MissionConfig(reward="generative", predictor="lama")
    out = {"load_avg_before": os.getloadavg()[0]}
    for label in ("first", "warm"):
        t0, c0 = time.perf_counter(), time.process_time()
        log = run_trial(town, cfg, np.random.default_rng(0), predictor=predictor)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        sim = float(log.duration_s)
        parts = {k: round(v, 3) for k, v in log.meta["timing_s"].items() if k not in ("wall", "cpu")}
        out[label] = {"sim_s": sim, "cpu_s": cpu, "wall_s": wall, "x_cpu": sim / cpu, "x_wall": sim / wall,
                      "parts_cpu_s": parts}
        print(f"{label:5s} trial: {sim / cpu:5.1f}x real time by CPU ({cpu:.2f} s), {sim / wall:5.1f}x by wall "
              f"clock; CPU s by part: " + ", ".join(f"{k} {v:.2f}" for k, v in parts.items() if v >= 0.005),
              flush=True)
    out["load_avg_after"] = os.getloadavg()[0]
    out["system_cpu_s"] = os.times().system
    print(f"system CPU of the process: {out['system_cpu_s']:.2f} s")
    print(f"load average {out['load_avg_before']:.2f} -> {out['load_avg_after']:.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
