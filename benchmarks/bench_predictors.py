"""Inference time of the map predictors per 200 x 200 map (encode + predict + decode).

Rows: ``prior``; ``lama`` at its default size with fresh weights (time does not depend on
the weights) in float32 and bfloat16 autocast; and every checkpoint shipped under
``src/genexplore/checkpoints/<name>/`` loaded through ``load_predictor`` (``ldm`` with
K = 4 samples per call, the others with 1, each as configured in its checkpoint; ``repaint``
is timed in ``bench_diffusion``, since one call is 910 UNet evaluations).  All with
``torch.set_num_threads(2)`` and (1), median of several calls after one warm-up call.

Run it as ``OMP_NUM_THREADS=1 python benchmarks/run.py predictors``: torch still uses 2
threads (``set_num_threads``), but numpy's OpenBLAS then runs the encoder's small matrix
products single-threaded.  On this shared 2-core machine a 2-thread OpenBLAS spin-waits when
other processes hold the cores and the 200 -> 128 encoding took 240 ms instead of 4 ms.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

MAP_SHAPE = (200, 200)
#: Samples per call for families that draw several (the entropy module uses K samples).
SAMPLES = {"ldm": 4}
TARGET_MS = 100.0
#: The speed target for the default ``lama`` on one core (ms per 200 x 200 map).
LAMA_TARGET_MS = 10.0


def _target(ms: float) -> dict:
    """The target keys of a row: text, operator and value (in the row's unit, ms)."""
    return {"target": f"<= {ms:g}", "target_op": "<=", "target_value": ms}


def _observed_map(seed: int = 0) -> np.ndarray:
    """A 200 x 200 map half seen: the truth-like pattern inside random discs, unknown elsewhere."""
    rng = np.random.default_rng(seed)
    h, w = MAP_SHAPE
    truth = np.ones(MAP_SHAPE, np.uint8)
    for _ in range(25):
        r, c = rng.integers(0, h - 20), rng.integers(0, w - 20)
        truth[r: r + rng.integers(8, 20), c: c + rng.integers(8, 20)] = 2
    rr, cc = np.mgrid[:h, :w]
    known = np.zeros(MAP_SHAPE, bool)
    for _ in range(30):
        known |= (rr - rng.uniform(0, h)) ** 2 + (cc - rng.uniform(0, w)) ** 2 < 20**2
    return np.where(known, truth, 0).astype(np.uint8)


def _time_ms(predictor, cells, n_samples: int, repeats: int) -> float:
    rng = np.random.default_rng(0)
    predictor.predict(cells, n_samples=n_samples, generator=rng)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        predictor.predict(cells, n_samples=n_samples, generator=rng)
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def run() -> list[dict]:
    import os

    import torch

    from genexplore.predictors import load_predictor, make_predictor
    from genexplore.predictors.lama import LamaConfig

    cells = _observed_map()
    load = f"load avg {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    rows = []
    root = Path(__file__).resolve().parents[1] / "src" / "genexplore" / "checkpoints"
    for threads in (2, 1):
        torch.set_num_threads(threads)
        note = f"{threads} torch thread(s), {load}"
        rows.append({"name": f"prior ms/map ({threads} thr)",
                     "value": _time_ms(make_predictor("prior"), cells, 1, 20), "unit": "ms",
                     **_target(TARGET_MS), "note": note})
        for dtype in ("float32", "bfloat16"):
            p = make_predictor("lama", LamaConfig(inference_dtype=dtype))
            rows.append({"name": f"lama default size {dtype} ms/map ({threads} thr)",
                         "value": _time_ms(p, cells, 1, 10), "unit": "ms", **_target(TARGET_MS),
                         "note": f"{p.n_parameters() / 1e6:.2f} M params, fresh weights, {note}"})
        for folder in sorted(root.glob("*/config.json")):
            name = folder.parent.name
            if name == "repaint":
                continue  # 910 UNet evaluations a call: timed in bench_diffusion instead
            k = SAMPLES.get(name, 1)
            dtypes = [None]
            if name == "lama":
                dtypes = ["float32", "bfloat16"]
            for dtype in dtypes:
                p = load_predictor(folder.parent)
                if dtype is not None:
                    p.config = dataclasses.replace(p.config, inference_dtype=dtype)
                repeats = 10 if name == "lama" else 2
                row = {"name": f"{name} shipped K={k} {dtype or ''} ms/map ({threads} thr)",
                       "value": _time_ms(p, cells, k, repeats), "unit": "ms", "note": note}
                if name == "lama" and threads == 1:
                    row.update(_target(LAMA_TARGET_MS))
                elif name == "lama":
                    row.update(_target(TARGET_MS))
                rows.append(row)
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in run():
        print(row)
