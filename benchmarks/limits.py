"""How far each hot path is from what this core can do: the limit table of docs/speed.md.

Run it as ``OMP_NUM_THREADS=1 python benchmarks/limits.py`` (about a minute; ``--json PATH``
also writes the rows; ``--quick`` uses fewer repeats).  ``python benchmarks/run.py limits``
runs the same rows through :mod:`bench_limits`, so ``make bench`` compares them with the last
results file like every other benchmark.

What is measured, all on one thread (``torch.set_num_threads(1)``; numba kernels are serial),
each time the minimum CPU time (``time.process_time``) of a few repeats, because the machine
is shared and a minimum is the figure least disturbed by the other jobs:

* **Peak of this core.**  A 2048 x 2048 float32 matrix product (``torch.mm``; 2 n^3 FLOPs)
  and a 3x3 convolution with 128 channels in and out on a 4 x 128 x 64 x 64 batch (the
  oneDNN path torch uses for the larger convolutions; 2 C_in C_out k^2 H W B FLOPs).  The
  convolution figure is the "convolution throughput" the targets refer to; each predictor's
  fraction is taken against this convolution timed in turn with the predictor (the machine's
  speed drifts, so a peak from other minutes would skew the ratio).
* **Predictors**, on one 200 x 200 map half seen (the map of ``bench_predictors``): the
  shipped ``lama`` per map (through ``predict``, so the 200 -> 128 encoding and decoding are
  in the time, as in a mission), ``ldm`` per sampler step (one latent-UNet call, batch K = 4,
  through the same trace ``predict`` uses) and per prediction (``predict`` with K = 4), and
  ``repaint`` per sampler step (one pixel-UNet call, K = 1) and per prediction (the step
  times the 910 UNet calls of its schedule: one real call would take tens of seconds; the
  scheduler's own element-wise work is left out).  FLOPs are counted with
  ``torch.utils.flop_counter.FlopCounterMode``, which counts matrix products, convolutions and
  attention only.  It has no formula for ``torch.fft``, so the Fourier units of ``lama`` are
  counted here by hand through its ``custom_mapping``: 2.5 N log2 N FLOPs per real 2-D
  transform of N = H x W points (half the usual 5 N log2 N of a complex radix-2 FFT), forward
  and inverse alike.  Element-wise work (GroupNorm, ReLU, padding, the sampler's updates) is
  not counted: the fraction of peak is that of the arithmetic that could run at peak.
* **Where ``lama``'s time goes**: each layer timed alone on its own input shape (CPU time:
  the profiler's clock times are useless on a loaded machine): every convolution (with its
  GFLOP/s and the kernel torch picks, oneDNN or its generic im2col path, found from the
  profiler's operator names), the GroupNorms, and the Fourier units' FFTs; the rest of the
  network's time is the element-wise work and the dispatch between.
* **Lidar** (``robot.lidar.scan_kernel``, 360 rays of 10 m on a 200 x 200 town, 2,000 scans
  from random free cells on an empty observed map): cells visited per second, the visits
  counted by a copy of the kernel's ray walk that only counts (built from the kernel's own
  step functions).  Two bounds: the memory bandwidth of this core (STREAM-like numpy copy and
  triad on 256 MB arrays, and the same on 32 KB arrays that stay in cache), and a scalar bound:
  the rate of a chain of dependent float64 additions (each step of the Amanatides-Woo walk
  adds one increment to the running boundary distance it compares next, so one ray cannot
  advance faster than one dependent addition per cell).
* **Travel-time search** (``robot.planner.dijkstra``, the allocator's full 8-connected search
  on the blocked map of a 200 x 200 town, from 20 free cells): nodes settled per second,
  against a simple bound: a two-pass chamfer sweep (each cell relaxed from 4 neighbours per
  pass, the same 8 relaxations per cell as the search, in raster order and without a queue).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
MAP_SHAPE = (200, 200)
#: K of ``ldm`` per prediction (the sample count its speed target is stated for).
LDM_K = 4


# ------------------------------------------------------------------------------------------
# timing helpers
# ------------------------------------------------------------------------------------------
def best_cpu_s(fn, repeats: int) -> float:
    """The minimum CPU time (s) of ``repeats`` calls of ``fn`` after one warm-up call."""
    fn()
    best = math.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def best_cpu_pair(fn, ref, repeats: int) -> tuple[float, float]:
    """Minimum CPU times (s) of ``fn`` and ``ref``, called in turn: both minima then come from
    the same minutes (this machine's speed drifts by tens of percent within an hour)."""
    fn()
    ref()
    best_fn = best_ref = math.inf
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        best_fn = min(best_fn, time.process_time() - t0)
        t0 = time.process_time()
        ref()
        best_ref = min(best_ref, time.process_time() - t0)
    return best_fn, best_ref


def fraction(achieved: float, bound: float) -> float:
    """``achieved / bound`` (nan when the bound is not positive)."""
    return achieved / bound if bound > 0 else float("nan")


# ------------------------------------------------------------------------------------------
# FLOP counting
# ------------------------------------------------------------------------------------------
def fft_flops(n_transforms: int, n_points: int) -> int:
    """FLOPs of ``n_transforms`` real 2-D FFTs of ``n_points`` points each: 2.5 N log2 N each."""
    if n_points <= 1:
        return 0
    return int(round(2.5 * n_transforms * n_points * math.log2(n_points)))


def _fft_mapping() -> dict:
    """``FlopCounterMode`` formulas for the real FFTs ``torch.fft.rfft2`` / ``irfft2`` call."""
    import torch

    aten = torch.ops.aten

    def r2c(x_shape, dim, *args, out_shape=None, **kwargs) -> int:
        n = math.prod(x_shape[d] for d in dim)
        return fft_flops(math.prod(x_shape) // n, n)

    def c2r(x_shape, dim, *args, out_shape=None, **kwargs) -> int:
        n = math.prod(out_shape[d] for d in dim)  # the real output's points
        return fft_flops(math.prod(out_shape) // n, n)

    def c2c(x_shape, dim, *args, out_shape=None, **kwargs) -> int:
        n = math.prod(x_shape[d] for d in dim)
        return 2 * fft_flops(math.prod(x_shape) // n, n)

    return {aten._fft_r2c: r2c, aten._fft_c2r: c2r, aten._fft_c2c: c2c}


def count_flops(fn) -> tuple[int, dict[str, int]]:
    """(total FLOPs, FLOPs per ATen operator) of one call of ``fn`` (FFTs by hand, see above).

    ``fn`` is called once before the count: a first ``predict`` builds its TorchScript trace,
    and tracing inside a dispatch mode fails."""
    from torch.utils.flop_counter import FlopCounterMode

    fn()
    with FlopCounterMode(display=False, custom_mapping=_fft_mapping()) as mode:
        fn()
    per_op = {str(k): int(v) for k, v in mode.get_flop_counts().get("Global", {}).items()}
    return int(mode.get_total_flops()), per_op


def conv_flops(c_in: int, c_out: int, k: int, h_out: int, w_out: int, batch: int = 1) -> int:
    """Multiply-adds x 2 of a dense 2-D convolution (``FlopCounterMode``'s convention)."""
    return 2 * c_in * c_out * k * k * h_out * w_out * batch


# ------------------------------------------------------------------------------------------
# peak of the core
# ------------------------------------------------------------------------------------------
def peak_matmul_gflops(n: int = 2048, repeats: int = 5) -> float:
    import torch

    a = torch.randn(n, n)
    b = torch.randn(n, n)
    out = torch.empty(n, n)
    s = best_cpu_s(lambda: torch.mm(a, b, out=out), repeats)
    return 2.0 * n**3 / s / 1e9


def conv_probe():
    """(call, FLOPs) of the convolution microbenchmark: 3x3, 128 -> 128 channels, 4 x 64 x 64."""
    import torch

    conv = torch.nn.Conv2d(128, 128, 3, padding=1, bias=False).eval()
    x = torch.randn(4, 128, 64, 64)

    def call():
        with torch.inference_mode():
            conv(x)

    return call, conv_flops(128, 128, 3, 64, 64, 4)


def peak_conv_gflops(repeats: int = 5) -> float:
    call, flops = conv_probe()
    return flops / best_cpu_s(call, repeats) / 1e9


# ------------------------------------------------------------------------------------------
# predictors
# ------------------------------------------------------------------------------------------
def observed_map(seed: int = 0) -> np.ndarray:
    """A 200 x 200 map half seen (the truth-like pattern inside random discs, unknown elsewhere)."""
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


def lama_figures(repeats: int) -> dict:
    """FLOPs and CPU time per map of the shipped ``lama``, with its time split by operator and
    each convolution layer's own rate."""
    import torch

    from genexplore.predictors import load_predictor

    cells = observed_map()
    p = load_predictor("lama")
    rng = np.random.default_rng(0)
    flops, per_op = count_flops(lambda: p.predict(cells, n_samples=1, generator=rng))
    probe, probe_flops = conv_probe()
    s, probe_s = best_cpu_pair(lambda: p.predict(cells, n_samples=1, generator=rng), probe, repeats)

    size = p.resolution
    x = (torch.rand(1, 1, size, size, generator=torch.Generator().manual_seed(1)) < 0.2).float()
    m = (torch.rand(1, 1, size, size, generator=torch.Generator().manual_seed(0)) < 0.5).float()
    model = p.model.eval()
    _, net_s = best_cpu_pair(lambda: p.predict(cells, n_samples=1, generator=rng),
                             lambda: p.run_traced("network", model, x, m), repeats)

    # each layer alone on its input shape: convolutions (and which kernel torch picks for them),
    # GroupNorms, and the Fourier units' two FFTs
    shapes: dict[str, tuple] = {}

    def keep_shape(name: str):
        def hook(mod, inp, out) -> None:  # returns None: the output stays as it is
            shapes.setdefault(name, (tuple(inp[0].shape), mod))
        return hook

    kinds = (torch.nn.Conv2d, torch.nn.ConvTranspose2d, torch.nn.GroupNorm)
    hooks = [mod.register_forward_hook(keep_shape(name)) for name, mod in model.named_modules()
             if isinstance(mod, kinds) or type(mod).__name__ == "FourierUnit"]
    with torch.inference_mode():
        model(x, m)
    for h in hooks:
        h.remove()
    layers = []
    other = {"groupnorm_s": 0.0, "fft_s": 0.0}
    with torch.inference_mode():
        for name, (shape, mod) in shapes.items():
            inp = torch.randn(shape)
            if type(mod).__name__ == "FourierUnit":
                def ffts(inp=inp):
                    torch.fft.irfft2(torch.fft.rfft2(inp, norm="ortho"), s=inp.shape[-2:], norm="ortho")
                other["fft_s"] += best_cpu_s(ffts, repeats)
                continue
            t = best_cpu_s(lambda mod=mod, inp=inp: mod(inp), repeats)
            if isinstance(mod, torch.nn.GroupNorm):
                other["groupnorm_s"] += t
                continue
            f, _ = count_flops(lambda mod=mod, inp=inp: mod(inp))
            layers.append({"layer": name, "input": list(shape), "kernel": list(mod.kernel_size),
                           "out_channels": mod.out_channels, "flops": f, "s": t,
                           "kernel_path": conv_path(lambda mod=mod, inp=inp: mod(inp))})
    return {"flops": flops, "flops_by_op": per_op, "s": s, "network_s": net_s, "layers": layers,
            "resolution": size, "conv_peak_paired_gflops": probe_flops / probe_s / 1e9, **other}


def conv_path(fn) -> str:
    """Which convolution kernel torch runs for ``fn``: ``onednn``, ``im2col`` (the generic
    unfold-and-multiply path torch takes for small inputs) or ``inside _convolution`` (no
    operator below it is recorded: the transposed convolutions), from the profiler's names."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        fn()
    names = {ev.key for ev in prof.key_averages()}
    if any("mkldnn" in n for n in names):
        return "onednn"
    if any("slow_conv" in n or "thnn" in n for n in names):
        return "im2col"
    return "inside _convolution"


def ldm_figures(repeats: int) -> dict:
    import torch

    from genexplore.predictors import load_predictor
    from genexplore.predictors.ldm import _unet_sample

    cells = observed_map()
    p = load_predictor("ldm")
    rng = np.random.default_rng(0)
    flops, _ = count_flops(lambda: p.predict(cells, n_samples=LDM_K, generator=rng))
    probe, probe_flops = conv_probe()
    s, probe_s = best_cpu_pair(lambda: p.predict(cells, n_samples=LDM_K, generator=rng), probe,
                               max(1, repeats // 2))
    cfg = p.config
    unet = p.model["unet"]
    in_ch = unet.config.in_channels
    inp = torch.randn(LDM_K, in_ch, cfg.latent_size, cfg.latent_size, generator=torch.Generator().manual_seed(0))
    t = p.make_scheduler().timesteps[0]
    with torch.inference_mode():
        step_flops, _ = count_flops(lambda: unet(inp, t))
        step_s = best_cpu_s(lambda: p.run_traced("unet", _unet_sample(unet), inp, t), repeats)
    return {"flops": flops, "s": s, "step_flops": step_flops, "step_s": step_s,
            "steps": cfg.num_inference_steps, "conv_peak_paired_gflops": probe_flops / probe_s / 1e9}


def maskgit_figures(repeats: int) -> dict:
    """FLOPs and CPU time of one shipped ``maskgit`` prediction of K = 4 samples (its shared
    first pass at batch 1, then its reveal rounds at batch K, encoding and decoding included)."""
    from genexplore.predictors import load_predictor

    cells = observed_map()
    p = load_predictor("maskgit")
    rng = np.random.default_rng(0)
    flops, _ = count_flops(lambda: p.predict(cells, n_samples=LDM_K, generator=rng))
    probe, probe_flops = conv_probe()
    s, probe_s = best_cpu_pair(lambda: p.predict(cells, n_samples=LDM_K, generator=rng), probe, repeats)
    return {"flops": flops, "s": s, "rounds": len(p.config.patch_px),
            "conv_peak_paired_gflops": probe_flops / probe_s / 1e9}


def repaint_figures(repeats: int) -> dict:
    import torch

    from genexplore.predictors import load_predictor

    p = load_predictor("repaint")
    model = p.model.eval()
    size = p.resolution
    x = torch.randn(1, 1, size, size, generator=torch.Generator().manual_seed(0))
    t = 500
    with torch.inference_mode():
        step_flops, _ = count_flops(lambda: model(x, t).sample)
        probe, probe_flops = conv_probe()
        step_s, probe_s = best_cpu_pair(lambda: model(x, t).sample, probe, repeats)
    n = p.n_unet_evaluations()
    return {"step_flops": step_flops, "step_s": step_s, "evaluations": n, "flops": n * step_flops,
            "s": n * step_s, "conv_peak_paired_gflops": probe_flops / probe_s / 1e9}


# ------------------------------------------------------------------------------------------
# memory bandwidth and a scalar bound
# ------------------------------------------------------------------------------------------
def stream_gbps(n: int, repeats: int) -> dict:
    """STREAM-like copy (``b = a``: 16 bytes per element) and triad (``a = b + s c``, which numpy
    runs in two passes, ``a = s c`` then ``a += b``: 40 bytes per element) in GB/s."""
    a = np.full(n, 1.0)
    b = np.full(n, 2.0)
    c = np.full(n, 3.0)
    reps = max(1, repeats * max(1, (1 << 22) // n))  # many repeats of the small arrays

    def copy():
        for _ in range(reps):
            np.copyto(b, a)

    def triad():
        for _ in range(reps):
            np.multiply(c, 3.0, out=a)
            np.add(a, b, out=a)

    return {"copy": 16.0 * n * reps / best_cpu_s(copy, repeats) / 1e9,
            "triad": 40.0 * n * reps / best_cpu_s(triad, repeats) / 1e9}


def _numba_kernels():
    """The benchmark's own numba helpers (compiled on first use; not cached: they are small)."""
    from numba import njit

    from genexplore.robot import lidar

    axis_setup = lidar._axis_setup
    advance = lidar._advance

    @njit
    def dependent_adds(n, inc):
        x = 0.0
        for _ in range(n):
            x = x + inc
        return x

    @njit
    def count_visits(truth, rows_f, cols_f, range_cells, cos_a, sin_a):
        """Cells entered by all rays of scans from each point (the start cell once per scan):
        the walk of ``lidar._cast_ray`` without its writes."""
        n_rows, n_cols = truth.shape
        total = 0
        for i in range(rows_f.shape[0]):
            row_f = rows_f[i]
            col_f = cols_f[i]
            r0 = int(math.floor(row_f))
            c0 = int(math.floor(col_f))
            if r0 < 0 or r0 >= n_rows or c0 < 0 or c0 >= n_cols:
                continue
            total += 1
            if truth[r0, c0] == 2:
                continue
            for k in range(cos_a.shape[0]):
                step_c, t_max_c, t_delta_c = axis_setup(col_f, cos_a[k])
                step_r, t_max_r, t_delta_r = axis_setup(row_f, sin_a[k])
                r = r0
                c = c0
                while True:
                    ok, r, c, t_max_r, t_max_c = advance(r, c, step_r, step_c, t_max_r, t_max_c,
                                                         t_delta_r, t_delta_c, range_cells)
                    if not ok or r < 0 or r >= n_rows or c < 0 or c >= n_cols:
                        break
                    total += 1
                    if truth[r, c] == 2:
                        break
        return total

    @njit
    def chamfer(closed2d):
        """Two raster passes of 8-neighbour relaxation (costs 1 and sqrt 2) from cell (1, 1)."""
        h, w = closed2d.shape
        d = np.full((h, w), np.inf)
        d[1, 1] = 0.0
        s2 = math.sqrt(2.0)
        for r in range(1, h - 1):
            for c in range(1, w - 1):
                if closed2d[r, c]:
                    continue
                v = d[r, c]
                v = min(v, d[r - 1, c - 1] + s2, d[r - 1, c] + 1.0, d[r - 1, c + 1] + s2, d[r, c - 1] + 1.0)
                d[r, c] = v
        for r in range(h - 2, 0, -1):
            for c in range(w - 2, 0, -1):
                if closed2d[r, c]:
                    continue
                v = d[r, c]
                v = min(v, d[r + 1, c + 1] + s2, d[r + 1, c] + 1.0, d[r + 1, c - 1] + s2, d[r, c + 1] + 1.0)
                d[r, c] = v
        return d

    return dependent_adds, count_visits, chamfer


def _town(seed: int = 3) -> np.ndarray:
    from genexplore.world.town import TownConfig, generate_town

    return generate_town(TownConfig(), np.random.default_rng(seed)).grid.cells


def lidar_figures(repeats: int, kernels) -> dict:
    from genexplore.robot.lidar import Lidar, LidarConfig, scan_kernel
    from genexplore.world.grid import FREE

    dependent_adds, count_visits, _ = kernels
    truth = _town()
    rng = np.random.default_rng(0)
    lidar = Lidar(LidarConfig(range_m=10.0, n_rays=360), resolution_m=0.5)
    free_r, free_c = np.nonzero(truth == FREE)
    pick = rng.choice(free_r.size, size=2000)
    rows_f = free_r[pick] + rng.random(pick.size)
    cols_f = free_c[pick] + rng.random(pick.size)
    no_mask = np.zeros((1, 1), dtype=bool)
    no_blocks = np.zeros((1, 1), dtype=np.int64)

    def scans() -> None:
        obs = np.zeros_like(truth)  # a fresh map: every visited cell is written as in a first scan
        for r, c in zip(rows_f, cols_f):
            scan_kernel(truth, r, c, lidar.range_cells, lidar.cos_a, lidar.sin_a, obs, no_mask, False,
                        no_blocks, -1)

    s = best_cpu_s(scans, repeats)
    visits = int(count_visits(truth, rows_f, cols_f, lidar.range_cells, lidar.cos_a, lidar.sin_a))
    n_add = 20_000_000
    add_s = best_cpu_s(lambda: dependent_adds(n_add, 1e-9), repeats)
    return {"scans": int(pick.size), "s": s, "visits": visits, "cells_per_s": visits / s,
            "dependent_adds_per_s": n_add / add_s, "bytes_per_visit": 2}


def planner_figures(repeats: int, kernels) -> dict:
    from genexplore.robot.planner import GridPlanner, dijkstra

    _, _, chamfer = kernels
    truth = _town()
    planner = GridPlanner(0.5, robot_radius_m=0.5)
    planner.update(truth)
    blocked = planner.blocked
    h, w = blocked.shape
    closed2d = np.pad(blocked, 1, constant_values=True)
    closed = closed2d.ravel()
    buckets = np.empty((3, 8 * closed.size + 1), dtype=np.int32)
    rng = np.random.default_rng(0)
    free_r, free_c = np.nonzero(~blocked)
    pick = rng.choice(free_r.size, size=20, replace=False)
    starts = [int((free_r[i] + 1) * (w + 2) + free_c[i] + 1) for i in pick]

    settled = sum(int(np.isfinite(dijkstra(closed, w + 2, st, buckets)[0]).sum()) for st in starts)
    s = best_cpu_s(lambda: [dijkstra(closed, w + 2, st, buckets) for st in starts], repeats)
    sweeps = 20
    sweep_s = best_cpu_s(lambda: [chamfer(closed2d) for _ in range(sweeps)], repeats)
    open_cells = int((~blocked).sum())
    return {"searches": len(starts), "s": s, "settled": settled, "settled_per_s": settled / s,
            "sweep_cells_per_s": sweeps * open_cells / sweep_s, "open_cells": open_cells,
            "shape": [h, w]}


# ------------------------------------------------------------------------------------------
# the table
# ------------------------------------------------------------------------------------------
def measure(repeats: int = 5) -> dict:
    """Every figure of the table (a dict of plain numbers; see the module docstring)."""
    import torch

    torch.set_num_threads(1)
    kernels = _numba_kernels()
    load_before = list(os.getloadavg())
    out = {"peak_matmul_gflops": peak_matmul_gflops(repeats=repeats),
           "peak_conv_gflops": peak_conv_gflops(repeats=repeats),
           "lama": lama_figures(repeats), "ldm": ldm_figures(repeats),
           "maskgit": maskgit_figures(repeats), "repaint": repaint_figures(repeats),
           "stream_dram": stream_gbps(1 << 25, max(2, repeats // 2)),
           "stream_cache": stream_gbps(1 << 12, repeats),
           "lidar": lidar_figures(repeats, kernels), "planner": planner_figures(repeats, kernels)}
    out["load_avg_before_after"] = [load_before[0], os.getloadavg()[0]]
    return out


def rows_from(f: dict) -> list[dict]:
    """The table's rows (the keys of ``benchmarks/run.py``: name, value, unit, note)."""
    rows = [
        {"name": "peak: float32 matmul 2048^3, 1 thread", "value": f["peak_matmul_gflops"], "unit": "GFLOP/s"},
        {"name": "peak: conv 3x3 128->128, 4x64x64, 1 thread", "value": f["peak_conv_gflops"], "unit": "GFLOP/s"},
    ]

    def predictor_row(name: str, flops: float, s: float, note: str, paired: float) -> list[dict]:
        rate = flops / s / 1e9
        return [
            {"name": f"{name}: FLOPs", "value": flops / 1e9, "unit": "GFLOP", "note": note},
            {"name": f"{name}: time", "value": s * 1e3, "unit": "ms", "note": "CPU time, 1 thread"},
            {"name": f"{name}: achieved", "value": rate, "unit": "GFLOP/s",
             "note": f"{100 * fraction(rate, paired):.0f} % of the conv peak measured in turn with it "
                     f"({paired:.0f} GFLOP/s)"},
        ]

    lama = f["lama"]
    fft = sum(v for k, v in lama["flops_by_op"].items() if "fft" in k)
    rows += predictor_row("lama per map", lama["flops"], lama["s"],
                          f"{fft / 1e6:.1f} MFLOP of it FFTs (counted by hand); network at "
                          f"{lama['resolution']}^2", lama["conv_peak_paired_gflops"])
    rows.append({"name": "lama network only (trace)", "value": lama["network_s"] * 1e3, "unit": "ms",
                 "note": f"{lama['flops'] / lama['network_s'] / 1e9:.1f} GFLOP/s"})
    layers = lama["layers"]
    conv_s = sum(layer["s"] for layer in layers)
    conv_flops_all = sum(layer["flops"] for layer in layers)
    head = [layer for layer in layers if layer["layer"] == "head"]
    rows.append({"name": "lama conv layers, each alone", "value": conv_s * 1e3, "unit": "ms",
                 "note": f"{conv_flops_all / conv_s / 1e9:.1f} GFLOP/s over {len(layers)} layers"})
    if head:
        h = head[0]
        rows.append({"name": "lama head conv (7x7, 18 -> 1) alone", "value": h["s"] * 1e3, "unit": "ms",
                     "note": f"{h['flops'] / h['s'] / 1e9:.1f} GFLOP/s, {h['kernel_path']}, "
                             f"{100 * h['flops'] / lama['flops']:.1f} % of the FLOPs"})
    rows.append({"name": "lama GroupNorms alone", "value": lama["groupnorm_s"] * 1e3, "unit": "ms"})
    rows.append({"name": "lama FFTs alone", "value": lama["fft_s"] * 1e3, "unit": "ms"})
    ldm = f["ldm"]
    rows += predictor_row("ldm per sampler step (UNet, K=4)", ldm["step_flops"], ldm["step_s"], "latent 16x16",
                          ldm["conv_peak_paired_gflops"])
    rows += predictor_row(f"ldm per prediction (K={LDM_K}, {ldm['steps']} steps)", ldm["flops"], ldm["s"],
                          "VAE encode + steps + decode", ldm["conv_peak_paired_gflops"])
    mg = f["maskgit"]
    rows += predictor_row(f"maskgit per prediction (K={LDM_K}, {mg['rounds']} reveal round(s))", mg["flops"],
                          mg["s"], "the lama network: one shared pass, then K in a batch",
                          mg["conv_peak_paired_gflops"])
    rp = f["repaint"]
    rows += predictor_row("repaint per sampler step (UNet, K=1)", rp["step_flops"], rp["step_s"], "pixels 64x64",
                          rp["conv_peak_paired_gflops"])
    rows += predictor_row(f"repaint per prediction ({rp['evaluations']} UNet calls)", rp["flops"], rp["s"],
                          "time = calls x step time (not run whole)", rp["conv_peak_paired_gflops"])
    for key, label in (("stream_dram", "256 MB arrays"), ("stream_cache", "32 KB arrays, in cache")):
        rows.append({"name": f"bandwidth copy, {label}", "value": f[key]["copy"], "unit": "GB/s",
                     "note": "numpy, 16 B/element"})
        rows.append({"name": f"bandwidth triad, {label}", "value": f[key]["triad"], "unit": "GB/s",
                     "note": "numpy (two passes), 40 B/element"})
    li = f["lidar"]
    bw_bound = f["stream_cache"]["copy"] * 1e9 / li["bytes_per_visit"]
    rows.append({"name": "lidar scan_kernel: cells visited", "value": li["cells_per_s"] / 1e6, "unit": "M/s",
                 "note": f"{li['visits'] / li['scans']:.0f} visits/scan, {li['s'] / li['scans'] * 1e6:.1f} us/scan"})
    adds = li["dependent_adds_per_s"]
    rows.append({"name": "lidar bound: dependent float adds", "value": adds / 1e6, "unit": "M/s",
                 "note": f"achieved {100 * fraction(li['cells_per_s'], adds):.0f} %"})
    rows.append({"name": "lidar bound: in-cache bandwidth / 2 B per visit", "value": bw_bound / 1e6, "unit": "M/s",
                 "note": f"achieved {100 * fraction(li['cells_per_s'], bw_bound):.1f} %"})
    pl = f["planner"]
    rows.append({"name": "dijkstra: nodes settled", "value": pl["settled_per_s"] / 1e6, "unit": "M/s",
                 "note": f"{pl['settled'] / pl['searches']:.0f} settled/search, "
                         f"{pl['s'] / pl['searches'] * 1e3:.2f} ms/search"})
    sweep = pl["sweep_cells_per_s"]
    rows.append({"name": "dijkstra bound: chamfer sweep, 8 relaxations/cell", "value": sweep / 1e6, "unit": "M/s",
                 "note": f"achieved {100 * fraction(pl['settled_per_s'], sweep):.0f} %"})
    load = f["load_avg_before_after"]
    for r in rows:
        r["note"] = (r.get("note", "") + f"; load {load[0]:.1f}-{load[1]:.1f}").lstrip("; ")
    return rows


def lama_breakdown(f: dict) -> list[str]:
    """Lines on where ``lama``'s network spends its time: its layers, each timed alone."""
    lama = f["lama"]
    net = lama["network_s"]
    conv = sum(layer["s"] for layer in lama["layers"])
    rest = net - conv - lama["groupnorm_s"] - lama["fft_s"]
    lines = [f"lama network (trace) {net * 1e3:.2f} ms CPU; its parts, each timed alone:",
             f"  convolutions   {conv * 1e3:6.2f} ms  ({100 * conv / net:.0f} %)",
             f"  GroupNorms     {lama['groupnorm_s'] * 1e3:6.2f} ms  ({100 * lama['groupnorm_s'] / net:.0f} %)",
             f"  FFTs (r + c2r) {lama['fft_s'] * 1e3:6.2f} ms  ({100 * lama['fft_s'] / net:.0f} %)",
             f"  the rest       {rest * 1e3:6.2f} ms  ({100 * rest / net:.0f} %: ReLU, adds, concatenations, "
             "slices, dispatch)",
             f"  predict - network: {(lama['s'] - net) * 1e3:.2f} ms (200 -> 128 encoding, decoding; "
             "a negative figure: within the noise of the two timings)",
             f"convolution layers (GFLOP/s; conv peak {f['peak_conv_gflops']:.0f}):"]
    for layer in lama["layers"]:
        rate = layer["flops"] / layer["s"] / 1e9
        lines.append(f"  {layer['layer']:<26} in {str(layer['input']):<18} k{layer['kernel'][0]} "
                     f"-> {layer['out_channels']:<4} {layer['flops'] / 1e6:6.1f} MFLOP "
                     f"{layer['s'] * 1e3:6.2f} ms {rate:6.1f} GFLOP/s  {layer['kernel_path']}")
    return lines


def print_rows(rows: list[dict]) -> None:
    print("| name | value | unit | note |")
    print("| --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['name']} | {r['value']:.4g} | {r['unit']} | {r.get('note', '')} |")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None, help="also write the figures and rows here")
    ap.add_argument("--quick", action="store_true", help="fewer repeats (noisier)")
    args = ap.parse_args(argv)
    f = measure(repeats=2 if args.quick else 5)
    rows = rows_from(f)
    print_rows(rows)
    print()
    print("\n".join(lama_breakdown(f)))
    if args.json is not None:
        args.json.write_text(json.dumps({"figures": f, "rows": rows}, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
