"""Joint uncertainty of K samples over boxes of cells: one building that some samples draw and
others do not counts once, not once per cell.

The per-cell signals (:mod:`genexplore.uncertainty.signals`) treat cells as independent: K
samples that each draw one unseen building in a different place give every cell of every such
building a high entropy, as if each cell were its own question.  Here the question is the
box: the K samples' thresholded outcomes on its unknown cells are put into groups
(:func:`outcome_groups`: a sample joins the first group whose first member it agrees with on
at least ``agreement`` of the cells), and the box's uncertainty is the entropy of the group
sizes (:func:`joint_box_entropy`): 0 bits when every sample tells the same story, 1 bit when
two stories are drawn twice each, 2 bits when all four differ.  The ``generative-joint``
reward (:class:`genexplore.allocation.rewards.JointBoxReward`) prices a task's box with it;
the ``joint-box`` signal (:class:`JointBoxEntropy`) gives it per cell, so that it can be scored
like the other signals.
"""

from __future__ import annotations

import numpy as np

from genexplore.uncertainty.signals import UncertaintySignal
from genexplore.world.grid import UNKNOWN

#: Side (cells) of the ``joint-box`` signal's boxes: the ``generative`` reward's 10 m box at the
#: towns' 0.5 m cells.  A signal does not know the cell size, so the box is set in cells.
JOINT_BOX_CELLS = 20
#: The share of a box's unknown cells on which two samples must agree to tell the same story.
JOINT_AGREEMENT = 0.9


def outcome_groups(outcomes: np.ndarray, agreement: float) -> np.ndarray:
    """Group ids ``[K]`` of the K boolean outcomes ``[K, n]``: in sample order, each joins the
    first group whose first member it agrees with on at least ``agreement`` of the n cells,
    else founds a new one (deterministic; with n = 0 every sample is one group)."""
    k, n = outcomes.shape
    ids = np.zeros(k, dtype=np.int64)
    reps: list[np.ndarray] = []
    need = agreement * n - 1e-9
    for i in range(k):
        for g, rep in enumerate(reps):
            if np.count_nonzero(outcomes[i] == rep) >= need:
                ids[i] = g
                break
        else:
            ids[i] = len(reps)
            reps.append(outcomes[i])
    return ids


def joint_box_entropy(samples: np.ndarray, unknown: np.ndarray, r0, r1, c0, c1,
                      agreement: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """Per box ``(bits, disagree_cells)``: the entropy of the outcome groups' sizes
    (:func:`outcome_groups` of the samples' thresholded unknown cells in the box) and the number
    of the box's unknown cells on which the groups' first members are not all equal."""
    samples = np.asarray(samples)
    k = samples.shape[0]
    bits = np.zeros(len(r0))
    disagree = np.zeros(len(r0), dtype=np.int64)
    if k < 2:
        return bits, disagree
    occupied = samples >= 0.5
    for j in range(len(r0)):
        box = (slice(int(r0[j]), int(r1[j])), slice(int(c0[j]), int(c1[j])))
        cells = unknown[box]
        if not cells.any():
            continue
        bits[j], differ = box_stories(occupied[(slice(None), *box)][:, cells], agreement)
        disagree[j] = int(np.count_nonzero(differ))
    return bits, disagree


def box_stories(outcomes: np.ndarray, agreement: float) -> tuple[float, np.ndarray]:
    """For the K boolean outcomes ``[K, n]`` of one box: the entropy (bits) of their
    :func:`outcome_groups`' sizes, and the cells ``[n]`` on which the groups' first members
    are not all equal (none when all K tell one story)."""
    ids = outcome_groups(outcomes, agreement)
    sizes = np.bincount(ids)
    if len(sizes) < 2:
        return 0.0, np.zeros(outcomes.shape[1], dtype=bool)
    f = sizes / outcomes.shape[0]
    first = outcomes[[int(np.flatnonzero(ids == g)[0]) for g in range(len(sizes))]]
    return float(-(f * np.log2(f)).sum()), (first != first[0]).any(axis=0)


class JointBoxEntropy(UncertaintySignal):
    """``joint-box``: the map tiled into boxes of :data:`JOINT_BOX_CELLS` cells a side (from the
    top-left corner; the last row and column of boxes may be smaller); in each box, the entropy
    of the K samples' outcome groups (:func:`joint_box_entropy`) is given to the unknown cells
    on which the groups' first members differ, and 0 to the others.  The latest step only (no
    memory); 0 everywhere for K = 1 (one sample tells one story).  Before the first update it
    is 1 bit everywhere, as for the other entropy signals."""

    name = "joint-box"

    def _reset_state(self) -> None:
        self._field = np.ones(self.shape)

    def _fold(self, pred, obs, truth) -> None:
        field = np.zeros(self.shape)
        k = pred.shape[0]
        if k >= 2:
            occupied = pred >= 0.5
            unknown = obs == UNKNOWN
            b = JOINT_BOX_CELLS
            h, w = self.shape
            for r in range(0, h, b):
                for c in range(0, w, b):
                    box = (slice(r, r + b), slice(c, c + b))
                    cells = unknown[box]
                    if not cells.any():
                        continue
                    bits, differ = box_stories(occupied[(slice(None), *box)][:, cells], JOINT_AGREEMENT)
                    values = np.zeros(len(differ))
                    values[differ] = bits
                    field[box][cells] = values
        self._field = field

    def _raw(self) -> np.ndarray:
        return self._field
