"""Inference backends side by side: ms per 200 x 200 map on ONE thread, at equal outputs.

For the shipped ``lama`` (batch 1, and the 8-way test-time augmentation batch of
``predictors/augment.py``) and the shipped ``ldm`` (K = 4 samples in one batch), each variant
runs the full ``predict`` (encode, network, decode), and its row states the largest absolute
difference of the returned probabilities from torch eager on the same map:

* ``torch eager``: the reference (``backend="torch"`` with ``trace_inference = False``: every
  module called from Python);
* ``TorchScript trace``: the default (``backend="torch"``: the same module replayed from a
  ``torch.jit.trace``, bit-identical to eager, :meth:`TorchPredictor.run_traced`);
* ``channels-last``: the torch module and its inputs in ``torch.channels_last``;
* ``bf16 autocast``: ``LamaConfig.inference_dtype="bfloat16"`` (the FFT stays float32);
* ``shift-sum head``: lama's last 7 x 7 convolution as a 1 x 1 convolution plus shifted sums
  (``lama.inference_network``, the graph the exported backends run);
* ``torch.compile``: inductor (only with ``GENEXPLORE_BENCH_COMPILE=1``: compiling takes
  minutes on a shared 2-core CPU; the compile time is in the note);
* ``onnx``: ``backend="onnx"`` (ONNX Runtime, CPU; the export is cached, so its first-call
  time in the note is the export or the cache read);
* ``openvino``: ``backend="openvino"``.

Timing: the variants run round-robin (one call of each in turn, ``ROUNDS`` rounds after a
warm-up call), so a burst of load from other processes hits all of them alike; the value is
the **minimum per-call thread CPU time** (``time.thread_time``, close to what a quiet core
gives); the median wall time is in the note.  ``torch.set_num_threads(1)``; run as
``OMP_NUM_THREADS=1 python benchmarks/run.py backends``.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

ROUNDS = int(os.environ.get("GENEXPLORE_BENCH_ROUNDS", "10"))
TARGETS = {"lama": 10.0, "lama tta8": 40.0, "ldm K=4": 400.0}


def _load() -> str:
    return "load avg " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def _variant(predictor, **attrs):
    """A shallow copy with its own cache of traced/exported graphs (eager unless told)."""
    p = copy.copy(predictor)
    p._exported = {}
    p.trace_inference = False
    for name, value in attrs.items():
        setattr(p, name, value)
    return p


def _channels_last(predictor):
    import torch

    p = _variant(predictor)
    p.model = copy.deepcopy(predictor.model).to(memory_format=torch.channels_last)
    base = p.to_tensor

    def to_tensor(array):
        t = base(array)
        return t.contiguous(memory_format=torch.channels_last) if t.ndim == 4 else t

    p.to_tensor = to_tensor
    return p


def _lama_variants(compile_too: bool):
    import torch

    from genexplore.predictors import load_predictor
    from genexplore.predictors.lama import inference_network

    default = load_predictor("lama")
    eager = _variant(default)
    out = {"torch eager": (eager, ""), "TorchScript trace (default)": (default, "trace")}
    out["channels-last"] = (_channels_last(eager), "")
    out["bf16 autocast"] = (_variant(eager, config=dataclasses.replace(
        eager.config, inference_dtype="bfloat16")), "")
    out["shift-sum head"] = (_variant(eager, model=inference_network(eager.model)), "")
    if compile_too:
        comp = _variant(eager, model=torch.compile(copy.deepcopy(eager.model)))
        out["torch.compile"] = (comp, "compile")
    for backend in ("onnx", "openvino"):
        try:
            out[backend] = (load_predictor("lama", backend=backend), "export")
        except ValueError as exc:  # the extra is not installed
            print(f"skip {backend}: {exc}", file=sys.stderr)
    return out


def _ldm_variants():
    from genexplore.predictors import load_predictor

    default = load_predictor("ldm")
    eager = _variant(default)
    out = {"torch eager": (eager, ""), "TorchScript trace (default)": (default, "trace"),
           "channels-last": (_channels_last(eager), "")}
    for backend in ("onnx", "openvino"):
        try:
            out[backend] = (load_predictor("ldm", backend=backend), "export")
        except ValueError as exc:
            print(f"skip {backend}: {exc}", file=sys.stderr)
    return out


def _compare(label: str, variants: dict, call, rounds: int) -> list[dict]:
    """Round-robin timing of ``call(predictor)`` for every variant; rows with max abs diffs."""
    first, outputs = {}, {}
    for name, (p, _) in variants.items():
        t0 = time.perf_counter()
        outputs[name] = call(p)
        first[name] = time.perf_counter() - t0
    cpu = {n: [] for n in variants}
    wall = {n: [] for n in variants}
    for _ in range(rounds):
        for name, (p, _) in variants.items():
            w0, c0 = time.perf_counter(), time.thread_time()
            call(p)
            cpu[name].append(1000.0 * (time.thread_time() - c0))
            wall[name].append(1000.0 * (time.perf_counter() - w0))
    ref = outputs["torch eager"]
    target = TARGETS.get(label)
    rows = []
    for name, (_, kind) in variants.items():
        diff = float(np.abs(outputs[name] - ref).max())
        note = (f"max |p - p_torch eager| = {diff:.1e}; wall median {np.median(wall[name]):.1f} ms"
                f"; 1 thread; {_load()}")
        if kind:
            note += f"; first call (incl. {kind}) {first[name]:.1f} s"
        row = {"name": f"{label} {name} ms/map (1 thr)", "value": float(min(cpu[name])),
               "unit": "ms", "note": note, "max_abs_diff": diff}
        if target is not None:
            row.update(target=f"<= {target:g}", target_op="<=", target_value=target)
        rows.append(row)
    return rows


def run() -> list[dict]:
    import torch
    from bench_predictors import _observed_map

    torch.set_num_threads(1)
    cells = _observed_map()
    rows = []
    lama = _lama_variants(os.environ.get("GENEXPLORE_BENCH_COMPILE") == "1")
    with torch.inference_mode():
        rows += _compare("lama", lama, lambda p: p.predict(cells), ROUNDS)
        from genexplore.predictors.augment import predict_augmented

        rows += _compare("lama tta8", lama, lambda p: predict_augmented(p, cells),
                         max(2, ROUNDS // 3))
    del lama
    ldm = _ldm_variants()
    with torch.inference_mode():
        rows += _compare("ldm K=4", ldm,
                         lambda p: p.predict(cells, n_samples=4, generator=0), max(2, ROUNDS // 4))
    return rows


if __name__ == "__main__":  # pragma: no cover
    for r in run():
        print(f"{r['name']:<45} {r['value']:9.1f} {r['unit']:<3} {r['note']}")
