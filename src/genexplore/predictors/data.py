"""Training batches from a snapshot store, read in chunks so memory stays small.

:class:`SnapshotBatches` walks the snapshots of one split of a
:class:`~genexplore.datagen.store.SnapshotStore` (paper-scale stores do not fit in memory)
and yields training batches forever, epoch after epoch.

Order and memory.  Each epoch permutes the maps, cuts the permutation into *chunks* of
``DataConfig.maps_per_chunk`` maps, and shuffles the snapshots within each chunk; batches are
consecutive runs of that order.  A chunk is read when the first batch needs it, with one read
of each map's shard (:func:`read_by_map`; the same result as :meth:`SnapshotStore.read`, and
like it checked against the map's checksums, so a damaged store raises
:class:`~genexplore.core.errors.DataError` instead of training on zeros), and
at most two chunks are held at once, so peak memory is about ``2 x maps_per_chunk x rollouts
x levels x H x W x 2`` bytes (about 0.3 GB for 16 maps x 90 snapshots of 200 x 200).

Determinism and resuming.  The epoch order depends only on ``(seed, epoch)`` and the random
choices of batch ``k`` (augmentation, synthetic masks) only on ``(seed, epoch, k)`` (through
``numpy.random.SeedSequence``), so the iterator's whole state is its position
``{"epoch", "batch"}`` (:meth:`SnapshotBatches.state_dict`); a resumed iterator yields exactly
the batches an uninterrupted one would have.

Batch format (a ``dict`` of CPU tensors; ``S`` is the model resolution, ``B`` the batch size;
every family's ``training_loss`` receives this, moved to its device)::

    image        float32 [B, 1, S, S]  encoded observation (genexplore.predictors.encoding.encode):
                                       occupied 0, free 1, unknown 0.5 (area-averaged)
    mask         float32 [B, 1, S, S]  1 = unknown (to inpaint), 0 = known
    target       float32 [B, 1, S, S]  truth occupancy probability (encoding.truth_to_image:
                                       fraction of the pixel's footprint that is occupied)
    truth_image  float32 [B, 1, S, S]  the truth in the input's polarity, 1 - target
                                       (occupied 0, free 1): what image-space diffusion models
                                       learn to generate
    level        float32 [B]           nominal coverage level of the snapshot (e.g. 0.5);
                                       NaN for a synthetic (large-mask) sample
    index        int64   [B, 3]        (map, rollout, level_idx) in the store

Options (:class:`DataConfig`): random dihedral augmentation (the 8 flips/rotations, applied
to observation and truth together on the grid, before encoding) and LaMa's large-mask
generation (random thick strokes and boxes; the observation is then the truth outside the
mask), mixed in with probability ``large_mask_prob``.  The paper found in-domain
(observation) masks matter, so they stay the default.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from genexplore.core.config import check_bool, check_int, check_number, check_range
from genexplore.core.errors import InputError
from genexplore.world.grid import UNKNOWN

BATCH_KEYS = ("image", "mask", "target", "truth_image", "level", "index")


@dataclass(frozen=True)
class DataConfig:
    """``split``: store split to read; ``levels``: coverage levels to use (None = all);
    ``maps_per_chunk``: maps read together (memory vs. shuffle quality);
    ``dihedral``: random flips/rotations; ``large_mask_prob``: fraction of samples whose
    mask is a LaMa-style synthetic large mask instead of the observation mask."""

    split: str = "train"
    levels: tuple[float, ...] | None = None
    maps_per_chunk: int = 16
    dihedral: bool = True
    large_mask_prob: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.split, str) or not self.split:
            raise InputError(f"split must be a non-empty string, got {self.split!r}")
        if self.levels is not None:
            if isinstance(self.levels, (str, bytes)) or not hasattr(self.levels, "__iter__"):
                raise InputError(f"levels must be a list of coverage fractions in (0, 1], "
                                 f"got {self.levels!r}")
            levels = tuple(check_number("level", v, low=0.0, high=1.0) for v in self.levels)
            if not levels or any(v <= 0.0 for v in levels):
                raise InputError(f"levels must be coverage fractions in (0, 1], got {self.levels!r}")
            object.__setattr__(self, "levels", levels)
        check_int("maps_per_chunk", self.maps_per_chunk, 1)
        check_bool("dihedral", self.dihedral)
        check_range("large_mask_prob", self.large_mask_prob, 0.0, 1.0)


def dihedral(arr: np.ndarray, k: int) -> np.ndarray:
    """One of the 8 symmetries of the square: ``k % 4`` quarter turns, then a flip if ``k >= 4``."""
    out = np.rot90(arr, k % 4, axes=(-2, -1))
    if k >= 4:
        out = out[..., ::-1]
    return np.ascontiguousarray(out)


def large_mask(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A LaMa-style large mask (``bool [H, W]``, True = unknown): thick random strokes + boxes.

    Following LaMa's "thick" / "box" generators: 1-4 polyline strokes of 2-6 segments with a
    width of 4-12 % of the map side, and 0-3 axis-aligned boxes of 10-50 % of the side; the
    mask covers on average about a third to a half of the map.
    """
    from skimage.draw import disk, polygon

    h, w = shape
    side = min(h, w)
    mask = np.zeros(shape, dtype=bool)
    for _ in range(int(rng.integers(1, 5))):
        width = max(1.0, rng.uniform(0.04, 0.12) * side)
        y, x = rng.uniform(0, h), rng.uniform(0, w)
        for _ in range(int(rng.integers(2, 7))):
            angle = rng.uniform(0, 2 * np.pi)
            length = rng.uniform(0.1, 0.4) * side
            y2 = float(np.clip(y + length * np.sin(angle), 0, h - 1))
            x2 = float(np.clip(x + length * np.cos(angle), 0, w - 1))
            ny, nx = -(x2 - x), (y2 - y)
            norm = max(np.hypot(ny, nx), 1e-9)
            oy, ox = ny / norm * width / 2, nx / norm * width / 2
            rr, cc = polygon([y - oy, y + oy, y2 + oy, y2 - oy], [x - ox, x + ox, x2 + ox, x2 - ox],
                             shape)
            mask[rr, cc] = True
            rr, cc = disk((y2, x2), width / 2, shape=shape)
            mask[rr, cc] = True
            y, x = y2, x2
    for _ in range(int(rng.integers(0, 4))):
        bh, bw = (rng.uniform(0.1, 0.5) * side for _ in range(2))
        y0, x0 = rng.uniform(0, h - bh), rng.uniform(0, w - bw)
        mask[int(y0): int(y0 + bh) + 1, int(x0): int(x0 + bw) + 1] = True
    return mask


def make_batch(
    snapshots: np.ndarray,
    truths: np.ndarray,
    resolution: int,
    rng: np.random.Generator,
    config: DataConfig,
    *,
    levels: np.ndarray | None = None,
    index: np.ndarray | None = None,
) -> dict[str, Any]:
    """Encode ``snapshots``/``truths`` (``uint8 [B, H, W]``) into one batch (module docstring)."""
    import torch

    from genexplore.predictors.encoding import encode, truth_to_image

    b = len(snapshots)
    s = int(resolution)
    image = np.empty((b, 1, s, s), np.float32)
    mask = np.empty_like(image)
    target = np.empty_like(image)
    lv = np.full(b, np.nan, np.float32) if levels is None else np.asarray(levels, np.float32).copy()
    for i in range(b):
        obs, truth = snapshots[i], truths[i]
        if config.dihedral:
            k = int(rng.integers(0, 8))
            obs, truth = dihedral(obs, k), dihedral(truth, k)
        if config.large_mask_prob > 0 and rng.random() < config.large_mask_prob:
            obs = np.where(large_mask(truth.shape, rng), UNKNOWN, truth).astype(np.uint8)
            lv[i] = np.nan
        enc = encode(obs, s)
        image[i, 0], mask[i, 0] = enc.image, enc.mask
        target[i, 0] = truth_to_image(truth, s)
    idx = np.zeros((b, 3), np.int64) if index is None else np.asarray(index, np.int64)
    return {
        "image": torch.from_numpy(image),
        "mask": torch.from_numpy(mask),
        "target": torch.from_numpy(target),
        "truth_image": torch.from_numpy(1.0 - target),
        "level": torch.from_numpy(lv),
        "index": torch.from_numpy(idx.copy()),
    }


class SnapshotBatches:
    """An endless, resumable, chunk-reading iterator of training batches (module docstring).

    ``store`` is a :class:`SnapshotStore` or a path to one.  Iterating yields batches from the
    current position on; :meth:`state_dict` / :meth:`load_state_dict` save and restore it.
    """

    def __init__(
        self,
        store: Any,
        *,
        resolution: int,
        batch_size: int,
        seed: int,
        config: DataConfig | None = None,
    ) -> None:
        from genexplore.datagen.store import SnapshotStore

        if isinstance(store, (str, Path)):
            store = SnapshotStore.open(store)
        self.store = store
        self.config = config or DataConfig()
        if self.config.split not in store.splits:
            raise InputError(
                f"dataset store {store.path} has no split {self.config.split!r}; "
                f"splits: {', '.join(store.splits) or 'none'}"
            )
        store.warn_unfinished(self.config.split)  # one line: training sees only finished maps
        self.resolution = check_int("resolution", resolution, 1)
        self.batch_size = check_int("batch_size", batch_size, 1)
        self.seed = check_int("seed", seed, 0)
        self.rows = store.index(self.config.split, levels=self.config.levels)
        if len(self.rows) < batch_size:
            raise InputError(
                f"split {self.config.split!r} of {store.path} has {len(self.rows)} snapshots"
                f"{' at levels ' + str(list(self.config.levels)) if self.config.levels else ''}, "
                f"fewer than one batch of {batch_size}"
            )
        self.level_values = store.levels(self.config.split)
        self.epoch = 0
        self.batch = 0
        self._order_epoch = -1
        self._order = np.empty(0, np.int64)
        self._chunk_of = np.empty(0, np.int64)
        self._cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    # -- position ---------------------------------------------------------------------------
    @property
    def batches_per_epoch(self) -> int:
        return len(self.rows) // self.batch_size

    def state_dict(self) -> dict[str, int]:
        return {"epoch": int(self.epoch), "batch": int(self.batch), "seed": self.seed,
                "n_rows": int(len(self.rows))}

    def load_state_dict(self, state: dict[str, int]) -> None:
        if int(state.get("n_rows", len(self.rows))) != len(self.rows):
            raise InputError(
                f"data position was saved for {state['n_rows']} snapshots, but split "
                f"{self.config.split!r} of {self.store.path} has {len(self.rows)}; the store "
                "changed since the checkpoint"
            )
        self.epoch, self.batch = int(state["epoch"]), int(state["batch"])

    # -- ordering and reading ---------------------------------------------------------------
    def _epoch_order(self, epoch: int) -> None:
        """Row order of ``epoch`` (maps permuted, chunked, shuffled within chunks)."""
        if self._order_epoch == epoch:
            return
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, epoch, 0]))
        maps = np.unique(self.rows[:, 0])
        perm = rng.permutation(maps)
        chunk_of_map = np.empty(int(maps.max()) + 1, np.int64)
        chunk_of_map[perm] = np.arange(len(perm)) // self.config.maps_per_chunk
        row_chunk = chunk_of_map[self.rows[:, 0]]
        order_parts = []
        for c in range(int(row_chunk.max()) + 1):
            members = np.flatnonzero(row_chunk == c)
            order_parts.append(rng.permutation(members))
        self._order = np.concatenate(order_parts)
        self._chunk_of = row_chunk[self._order]
        self._order_epoch = epoch
        self._cache.clear()

    def _chunk(self, chunk: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row ids, snapshots, truths) of one chunk, read once and kept while needed."""
        if chunk not in self._cache:
            for old in sorted(self._cache):
                if old < chunk - 1:
                    del self._cache[old]
            members = np.sort(self._order[self._chunk_of == chunk])
            snaps, truths = read_by_map(self.store, self.config.split, self.rows[members])
            self._cache[chunk] = (members, snaps, truths)
        return self._cache[chunk]

    def _read_rows(self, order_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = self._order[order_pos]
        chunks = self._chunk_of[order_pos]
        h, w = self.store.shape(self.config.split)
        snaps = np.empty((len(rows), h, w), np.uint8)
        truths = np.empty_like(snaps)
        for c in np.unique(chunks):
            members, cs, ct = self._chunk(int(c))
            sel = np.flatnonzero(chunks == c)
            where = np.searchsorted(members, rows[sel])
            snaps[sel], truths[sel] = cs[where], ct[where]
        return rows, snaps, truths

    def next_batch(self) -> dict[str, Any]:
        """The batch at the current position; advances the position."""
        if self.batch >= self.batches_per_epoch:
            self.epoch, self.batch = self.epoch + 1, 0
        self._epoch_order(self.epoch)
        pos = np.arange(self.batch * self.batch_size, (self.batch + 1) * self.batch_size)
        rows, snaps, truths = self._read_rows(pos)
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.epoch, self.batch, 1]))
        idx = self.rows[rows]
        batch = make_batch(snaps, truths, self.resolution, rng, self.config,
                           levels=self.level_values[idx[:, 2]], index=idx)
        self.batch += 1
        return batch

    def __iter__(self) -> Iterator[dict[str, Any]]:
        while True:
            yield self.next_batch()


def read_by_map(store: Any, split: str, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Like :meth:`SnapshotStore.read` (same result), but one read per *map*.

    The store keeps each map's snapshots in one shard (schema in
    :mod:`genexplore.datagen.store.schema`), so reading ``snapshots[map]`` whole and picking rows
    from it is far faster than one read per snapshot when a chunk holds many of a map's
    snapshots, as training chunks do.  ``rows`` must be sorted by map.  Every map read is
    checked against its checksums (:meth:`SnapshotStore.map_snapshots`), so a damaged map
    raises :class:`~genexplore.core.errors.DataError` naming the store, the map and the array.
    """
    rows = np.asarray(rows)
    h, w = store.shape(split)
    snaps = np.empty((len(rows), h, w), np.uint8)
    truths = np.empty_like(snaps)
    maps, starts = np.unique(rows[:, 0], return_index=True)
    bounds = list(starts[1:]) + [len(rows)]
    for m, lo, hi in zip(maps, starts, bounds):
        block = store.map_snapshots(split, int(m))  # [R, L, H, W], checked
        part = rows[lo:hi]
        snaps[lo:hi] = block[part[:, 1], part[:, 2]]
        truths[lo:hi] = store.truth(split, int(m))
    return snaps, truths


def iter_rows(
    store: Any, split: str, rows: np.ndarray, chunk_rows: int = 256
) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Read ``rows`` (``[N, 3]``) of ``split`` in chunks of ``chunk_rows``, in order.

    Yields ``(rows_chunk, snapshots, truths)``; used by evaluation to stream a test split.
    """
    for start in range(0, len(rows), chunk_rows):
        part = rows[start: start + chunk_rows]
        snaps, truths = store.read(split, part)
        yield part, snaps, truths


def dataset_summary(store: Any, split: str, levels: Sequence[float] | None = None) -> dict:
    """Maps, snapshots and levels of one split, for model cards."""
    rows = store.index(split, levels=levels)
    return {
        "path": str(store.path),
        "split": split,
        "maps": int(len(np.unique(rows[:, 0]))) if len(rows) else 0,
        "snapshots": int(len(rows)),
        "levels": [float(v) for v in store.levels(split)],
        "shape": list(store.shape(split)),
        "seed": store.attrs.get("seed"),
    }


__all__ = ["BATCH_KEYS", "DataConfig", "SnapshotBatches", "dihedral", "large_mask", "make_batch",
           "iter_rows", "read_by_map", "dataset_summary"]
