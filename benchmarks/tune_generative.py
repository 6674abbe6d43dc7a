"""The tuning run behind the ``generative`` setting's defaults (REPRODUCTION.md, "Tuning").

Each variant of the generative setting (signal, task options, reward floor) and the visible
baseline run on the tuning towns, seeds (1, 0)-(1, 5): other towns than the experiment's
(seed 0), so the reported comparison is not tuned on the towns it is reported on.  Prints the
median time to 99.8 % and 99 % predicted-map accuracy per variant.  Resumable (each variant is
an experiment folder under ``--out``).  About 1 minute per variant on 2 cores::

    python benchmarks/tune_generative.py --out out/tune                 # every variant
    python benchmarks/tune_generative.py --out out/tune predictive oracle
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np


def variants() -> dict:
    from genexplore.mission import MissionConfig
    from genexplore.uncertainty.signals import SignalConfig

    base = MissionConfig(predictor="lama")
    covering_1 = dataclasses.replace(base.tasks, min_uncertainty_cells=1)

    def gen(**kw):
        return ("generative", dataclasses.replace(base, **kw))

    return {
        "visible": ("visible", base),
        "stream": gen(entropy=SignalConfig(signal="stream"), tasks=covering_1),
        "predictive": gen(entropy=SignalConfig(signal="predictive"), tasks=covering_1),
        "stream_split": gen(entropy=SignalConfig(signal="stream"),
                            tasks=dataclasses.replace(covering_1, uncertainty_split=True)),
        "stream_thr03": gen(entropy=SignalConfig(signal="stream"),
                            tasks=dataclasses.replace(covering_1, uncertainty_threshold_bits=0.3)),
        "stream_tau2": gen(entropy=SignalConfig(signal="stream", stream_tau_steps=2.0), tasks=covering_1),
        "predictive_fb01": gen(entropy=SignalConfig(signal="predictive"), tasks=covering_1,
                               reward_fallback_weight=0.01),
        "predictive_min4": gen(entropy=SignalConfig(signal="predictive")),  # the shipped default
        "oracle": gen(entropy=SignalConfig(signal="oracle"), tasks=covering_1),
    }


def main() -> None:
    from genexplore.experiment.config import ExperimentConfig
    from genexplore.experiment.run import load_logs, run_experiment

    table = variants()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"variants (default: all): {', '.join(table)}")
    parser.add_argument("--out", required=True)
    parser.add_argument("--trials", type=int, default=6)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    for name in args.names or list(table):
        setting, mission = table[name]
        cfg = ExperimentConfig(rewards=(setting,), trials=args.trials, seed=1, mission=mission)
        out = f"{args.out}/{name}"
        run_experiment(cfg, out, workers=args.workers, progress=False)
        logs = load_logs(out, cfg)[setting]
        t998 = [log.time_to_reach("pred_acc_observable", 0.998) for log in logs]
        t99 = [log.time_to_reach("pred_acc_observable", 0.99) for log in logs]
        print(f"{name:16s} 99.8 %: median {np.nanmedian(t998):6.1f} s {np.round(t998, 1)}   "
              f"99 %: median {np.nanmedian(t99):6.1f} s", flush=True)


if __name__ == "__main__":
    main()
