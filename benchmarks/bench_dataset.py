"""Data set generation speed and memory at paper map size (200 x 200 cells, 10 rollouts x 9
levels per map), on 2 local workers through the real CLI.

The paper-scale training set (2000 maps, 180,000 snapshots) is too long for a benchmark
run, so the benchmark generates two smaller training sets (``SMALL`` and ``LARGE`` maps) and
extrapolates the paper-scale time from the measured rate of the larger one.  Memory and CPU
time are sampled with psutil over the whole process tree (the CLI parent, the forkserver and
the worker processes; ``RUSAGE_CHILDREN`` would miss the workers, which the forkserver, not
the CLI, reaps).  Peak memory of the two sizes shows whether it stays flat as the data set
grows (generation streams into the store).

The machine is shared, so the wall-clock rate depends on what else runs; the benchmark also
reports the rate two otherwise idle cores would give, from the CPU-seconds the process tree
used (imports and start-up included), and prints the load average beside the figures.

Before those runs, :func:`stage_profile` times the parts of the pipeline for a few maps in
this process (CPU time, one core): town generation (town, observable mask, potential field),
the rollouts (bounce walk, lidar and fusion run in one numba kernel; the walk's share is
timed by walking without a lidar, :func:`_walk_s_per_step`), the block's pickle round trip
(what the transfer from a worker costs), and the writer's parts (checksums, the snapshot
shard, truth and labels, the small rows).  Each row gives ms per map and its share of the
total.

Run: ``python benchmarks/run.py dataset`` (1-2 minutes on 2 idle cores).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SMALL, LARGE = 6, 20
WORKERS = 2
PAPER_TRAIN_SNAPSHOTS = 180_000


def _generate(n_maps: int, root: Path) -> dict:
    import psutil

    from genexplore.core.config import save_config
    from genexplore.datagen.generate import TRAIN_LEVELS, DatasetConfig, SplitConfig
    from genexplore.datagen.store import SnapshotStore

    cfg = DatasetConfig(seed=0, splits=(SplitConfig("train", n_maps, 10, TRAIN_LEVELS),))
    cfg_file = save_config(root / f"cfg{n_maps}.json", cfg)
    out = root / f"train{n_maps}.zarr"
    cmd = [sys.executable, "-m", "genexplore", "dataset", "generate", "--config",
           str(cfg_file), "--out", str(out), "--workers", str(WORKERS), "--no-progress"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    parent = psutil.Process(proc.pid)
    peak_tree = 0
    peak_rss: dict[int, int] = {}
    cpu: dict[int, float] = {}  # last CPU-seconds seen per process of the tree
    while proc.poll() is None:
        rss_now = 0
        try:
            procs = [parent, *parent.children(recursive=True)]
        except psutil.Error:
            procs = []
        for p in procs:
            try:
                with p.oneshot():
                    rss = p.memory_info().rss
                    t = p.cpu_times()
            except psutil.Error:
                continue
            rss_now += rss
            peak_rss[p.pid] = max(peak_rss.get(p.pid, 0), rss)
            cpu[p.pid] = t.user + t.system
        peak_tree = max(peak_tree, rss_now)
        time.sleep(0.05)
    stdout, stderr = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"dataset generate failed: {stderr[-2000:]}")
    store = SnapshotStore.open(out)
    summary = store.summary()
    snaps = summary["splits"]["train"]["snapshots"]
    # the CLI prints the rate of the generation loop itself (after imports and worker start)
    loop_rate = float(re.search(r"\(([\d.]+) snapshots/s\)", stdout).group(1))
    return {
        "snapshots": snaps, "wall_s": wall, "loop_rate": loop_rate,
        "peak_tree_mib": peak_tree / 2**20,
        "peak_parent_mib": peak_rss.get(proc.pid, 0) / 2**20,
        "peak_process_mib": max(peak_rss.values(), default=0) / 2**20,
        "n_processes": len(peak_rss), "bytes": summary["size_bytes"],
        "cpu_s": sum(cpu.values()), "load": os.getloadavg()[0],
    }


PROFILE_MAPS = 3
WALK = "rollouts: bounce walk (potential field, collision checks)"
LIDAR = "rollouts: lidar scans + fusion into the team map (rest of the numba kernel)"


def _walk_s_per_step(truth, cfg) -> float:
    """CPU seconds of one bounce-walk step of the whole team without the lidar.

    The walk does not depend on what the robots have seen (only the stop does), so a rollout
    whose scan blocks say no cell is left to see walks the same kind of path with no scans
    until ``max_time_s``; its time per step is the walk's share of a rollout.
    """
    import dataclasses

    import numpy as np

    from genexplore.datagen.robots import map_field, run_rollout

    one = np.zeros(truth.shape, dtype=bool)
    one[0, 0] = True  # one cell to see (coverage needs one), hidden from the scans below
    field = dataclasses.replace(map_field(truth, cfg.bounce, one),
                                block_counts=np.zeros_like(map_field(truth, cfg.bounce, one).block_counts))
    t0 = time.process_time()
    rollout = run_rollout(truth, (0.5,), np.random.default_rng(0), config=cfg.bounce,
                          lidar=cfg.lidar, observable=one, field=field)
    return (time.process_time() - t0) / (rollout.paths_m.shape[1] - 1)


def stage_profile(n_maps: int = PROFILE_MAPS) -> list[dict]:
    """Per-stage CPU time per map (one core, this process), as rows (see the module doc)."""
    import pickle

    import numpy as np

    from genexplore.datagen import generate as gen
    from genexplore.datagen import store as ds
    from genexplore.datagen.robots import run_rollout
    from genexplore.datagen.store.writer import _ShardEncoder
    from genexplore.world.grid import observable_mask
    from genexplore.world.town import generate_town

    cfg = gen.DatasetConfig(seed=0, splits=(gen.SplitConfig("train", n_maps + 1, 10,
                                                            gen.TRAIN_LEVELS),))
    gen.generate_map_block(cfg, "train", n_maps)  # compile / load the numba cache
    t: dict[str, float] = {}

    def add(name: str, t0: float) -> float:
        now = time.process_time()
        t[name] = t.get(name, 0.0) + now - t0
        return now

    blocks = []
    for m in range(n_maps):
        ss = np.random.SeedSequence(gen.map_seed(cfg.seed, "train", m))
        town_ss, rollout_ss = ss.spawn(2)
        t0 = time.process_time()
        town_rng = np.random.default_rng(town_ss)
        field = None
        while field is None:  # as generate_map_block: the next town when robots cannot start
            town = generate_town(cfg.town, town_rng)
            observable = observable_mask(town.grid)
            field = gen._map_field_or_none(town.grid, cfg.bounce, observable)
        t0 = add("town generation (town, observable mask, potential field)", t0)
        rollouts = [run_rollout(town.grid, gen.TRAIN_LEVELS, np.random.default_rng(child),
                                config=cfg.bounce, lidar=cfg.lidar, observable=observable,
                                field=field) for child in rollout_ss.spawn(10)]
        t1 = time.process_time()
        walk_s = _walk_s_per_step(town.grid, cfg) * sum(r.paths_m.shape[1] - 1 for r in rollouts)
        t[WALK] = t.get(WALK, 0.0) + walk_s
        t[LIDAR] = t.get(LIDAR, 0.0) + (t1 - t0) - walk_s
        t0 = time.process_time()
        n_l = len(gen.TRAIN_LEVELS)
        snaps = np.zeros((len(rollouts), n_l, *town.grid.shape), dtype=np.uint8)
        cov = np.full((len(rollouts), n_l), np.nan, dtype=np.float32)
        time_s = np.full((len(rollouts), n_l), np.nan, dtype=np.float32)
        valid = np.zeros((len(rollouts), n_l), dtype=bool)
        for r, rollout in enumerate(rollouts):  # as generate_map_block does
            for snap in rollout.snapshots:
                j = int(np.argmin(np.abs(np.asarray(gen.TRAIN_LEVELS) - snap.level)))
                snaps[r, j], cov[r, j], time_s[r, j], valid[r, j] = (
                    snap.cells, snap.coverage, snap.time_s, True)
        block = ds.MapBlock(map_index=m, truth=town.grid.cells.astype(np.uint8),
                            labels=np.asarray(town.labels, dtype=np.int32), snapshots=snaps,
                            coverage=cov, time_s=time_s, valid=valid)
        t0 = add("block assembly (snapshot copies into the map's arrays)", t0)
        blocks.append(block)
        pickle.loads(pickle.dumps(block, protocol=pickle.HIGHEST_PROTOCOL))
        add("transfer: pickle round trip of the block", t0)

    with tempfile.TemporaryDirectory(prefix="bench_dataset_stages_") as tmp:
        with ds.StoreWriter.open_or_create(Path(tmp) / "s.zarr", gen._layouts(cfg),
                                           gen.store_attrs(cfg),
                                           flush_maps=ds.FLUSH_MAPS) as writer:
            arrays = writer._split("train")
            encoder = _ShardEncoder.for_array(arrays["snapshots"])
            for b in blocks:
                t0 = time.process_time()
                sums = [[ds.checksum(x) for x in row] for row in b.snapshots]
                ds.checksum(b.truth), ds.checksum(b.labels)
                t0 = add("writer: BLAKE2b checksums", t0)
                encoder.write(b.map_index, b.snapshots)
                t0 = add("writer: snapshot shard (zstd 3, 90 chunks) + file", t0)
                arrays["truth"][b.map_index] = b.truth
                arrays["labels"][b.map_index] = b.labels
                add("writer: truth + labels (zarr)", t0)
                del sums
            t0 = time.process_time()
            for b in blocks:
                writer.write_map("train", b)
            writer.flush()
            whole = time.process_time() - t0
    writer_parts = sum(v for k, v in t.items() if k.startswith("writer"))
    t["writer: small rows, batched (write_map minus the above)"] = max(whole - writer_parts, 0.0)
    total = sum(t.values())
    note = f"CPU time per map, {n_maps} maps x 10 rollouts x 9 levels, one core; load average " \
           f"{os.getloadavg()[0]:.1f}"
    return [{"name": f"stage: {k}", "value": v / n_maps * 1e3, "unit": "ms/map",
             "note": f"{100 * v / total:.1f} % of {total / n_maps * 1e3:.0f} ms/map; {note}"}
            for k, v in t.items()]


def run() -> list[dict]:
    stages = stage_profile()
    with tempfile.TemporaryDirectory(prefix="bench_dataset_") as tmp:
        small = _generate(SMALL, Path(tmp))
        large = _generate(LARGE, Path(tmp))
    rate = large["loop_rate"]
    wall_rate = large["snapshots"] / large["wall_s"]
    # what 2 otherwise idle cores give: CPU-seconds of the whole tree (parent, workers, imports;
    # sampled, so up to 50 ms per process may be missed)
    cpu_rate = WORKERS * large["snapshots"] / large["cpu_s"]
    note = (f"{LARGE} maps x 90 snapshots, 200x200, workers={WORKERS}, through the CLI; "
            f"load average {large['load']:.1f} on {os.cpu_count()} cores")
    return stages + [
        {"name": "train snapshots per second (generation loop)", "value": rate,
         "unit": "snap/s", "target": ">= 300", "target_op": ">=", "target_value": 300.0,
         "note": note},
        {"name": "train snapshots per second (wall, incl. start-up)", "value": wall_rate,
         "unit": "snap/s", "note": note},
        {"name": "paper-scale training set (180,000 snapshots), extrapolated",
         "value": PAPER_TRAIN_SNAPSHOTS / rate / 60, "unit": "min", "target": "<= 10",
         "target_op": "<=", "target_value": 10.0,
         "note": f"180,000 / measured loop rate at {LARGE} maps; {note}"},
        {"name": "train snapshots per second on 2 idle cores (from CPU time)", "value": cpu_rate,
         "unit": "snap/s", "target": ">= 300", "target_op": ">=", "target_value": 300.0,
         "note": f"{WORKERS} x snapshots / CPU-seconds of parent + workers; {note}"},
        {"name": "paper-scale training set on 2 idle cores, extrapolated",
         "value": PAPER_TRAIN_SNAPSHOTS / cpu_rate / 60, "unit": "min", "target": "<= 10",
         "target_op": "<=", "target_value": 10.0, "note": "180,000 / CPU-time rate"},
        {"name": f"peak RSS, process tree, {SMALL} maps", "value": small["peak_tree_mib"],
         "unit": "MiB", "note": "parent + workers, psutil sampled every 50 ms"},
        {"name": f"peak RSS, process tree, {LARGE} maps", "value": large["peak_tree_mib"],
         "unit": "MiB", "target": "flat vs the smaller run",
         "note": "parent + workers, psutil sampled every 50 ms"},
        {"name": f"peak RSS, parent (single writer), {LARGE} maps",
         "value": large["peak_parent_mib"], "unit": "MiB"},
        {"name": "peak RSS, largest single process", "value": large["peak_process_mib"],
         "unit": "MiB", "target": "<= 2048 per worker", "target_op": "<=", "target_value": 2048.0,
         "note": f"{large['n_processes']} processes in the tree (CLI, forkserver, workers)"},
        {"name": "store size per snapshot (zstd)", "value": large["bytes"] / large["snapshots"],
         "unit": "B", "note": "40,000 B uncompressed"},
        {"name": "paper-scale training store on disk, extrapolated",
         "value": large["bytes"] / large["snapshots"] * PAPER_TRAIN_SNAPSHOTS / 2**30,
         "unit": "GiB", "note": "7.2 GB uncompressed"},
    ]


if __name__ == "__main__":
    for row in run():
        print(row)
