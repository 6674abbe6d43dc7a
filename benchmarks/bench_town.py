"""Town generation speed (paper default 200 x 200 cells) and map encoding/decoding speed."""

from __future__ import annotations

import time

import numpy as np


def _time_ms(fn, n: int) -> tuple[float, float]:
    """Median wall time and median CPU time of ``fn(i)`` over ``n`` calls, in milliseconds.

    The CPU time is reported too because this 2-core machine is shared: under load the wall
    time grows while the process's own CPU time stays close to the unloaded figure.
    """
    wall, cpu = [], []
    for i in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        fn(i)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1000.0 * float(np.median(wall)), 1000.0 * float(np.median(cpu))


def _row(name: str, timing: tuple[float, float], **extra) -> dict:
    wall, cpu = timing
    note = f"CPU {cpu:.3g} ms" + (f"; {extra.pop('note')}" if "note" in extra else "")
    return {"name": name, "value": wall, "unit": "ms", "note": note, **extra}


def run() -> list[dict]:
    from genexplore.predictors.encoding import decode, encode
    from genexplore.world.town import TownConfig, generate_town, town_from_seed

    town_from_seed(0)  # warm imports
    cfg = TownConfig()
    rows = [_row("generate_town 200x200 (median of 200 seeds)",
                 _time_ms(lambda i: generate_town(cfg, np.random.default_rng(i)), 200),
                 target="< 20", note="wall time; shapely placement + matplotlib point-in-polygon")]
    big = TownConfig(size_m=(200.0, 200.0))
    rows.append(_row("generate_town 400x400 (200 m map, median of 50)",
                     _time_ms(lambda i: generate_town(big, np.random.default_rng(i)), 50)))
    observed = town_from_seed(1).grid.cells.copy()
    observed[:, 100:] = 0
    enc = encode(observed, 128)
    prob = np.random.default_rng(0).random((8, 128, 128)).astype(np.float32)
    rows.append(_row("encode 200x200 -> 128", _time_ms(lambda i: encode(observed, 128), 100)))
    rows.append(_row("decode 8 x 128 -> 200x200", _time_ms(lambda i: decode(prob, enc), 50)))
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
