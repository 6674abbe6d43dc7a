"""Generative entropy: a per-cell occupancy belief fed by the stream of predicted maps.

The paper (Section "Generative Entropy") keeps a belief ``p_i = p(m_i = occupied)`` for every
cell, treats each predicted map as a noisy observation of the whole map, and defines the
generative entropy of a cell as the binary entropy of that belief,
``H_i = -p_i log2 p_i - (1 - p_i) log2 (1 - p_i)``.  Cells predicted the same way again and
again become confident (low entropy) up to a saturation bound; cells whose prediction keeps
changing stay uncertain and attract the robots.  The paper gives no sensor model or bound;
the choices made here are:

* **Log-odds update.**  The belief is stored as log-odds ``l_i``; one prediction adds
  ``logit(s(q_i)) - logit(prior)`` where ``q_i`` is the predicted occupancy probability of the
  cell (a binary prediction is ``q in {0, 1}``), then ``l_i`` is clamped to
  ``[-saturation_logodds, +saturation_logodds]``.
* **Inverse sensor model.**  ``s(q) = p_miss + q * (p_hit - p_miss)``: a cell predicted
  occupied is an observation with hit probability ``p_hit``, one predicted free an
  observation with probability ``p_miss``, and a probabilistic prediction interpolates
  linearly between them, so ``q = 0.5`` is (for the symmetric default) no evidence at all.
  Defaults ``p_hit = 0.7``, ``p_miss = 0.3``: the prediction is symmetric evidence, unlike
  a lidar's (OctoMap's 0.7 / 0.4), because a predicted free cell is no more or less reliable
  than a predicted occupied one.
* **Saturation.**  Default ``saturation_logodds = 3.5`` (``p = 0.971``, ``H = 0.19`` bits,
  OctoMap's upper clamp): five agreeing binary predictions (12.5 s of simulated time at the
  paper's 2.5 s period) reach the bound, and about as many opposite ones undo it, so the
  field keeps tracking a predictor that changes its mind when new observations arrive, while
  confidently predicted cells (the empty periphery) fall to a fifth of the entropy of cells
  the predictor keeps flipping.
* **Observed cells** carry no generative entropy: their belief is pinned to the observation
  (exactly 0 or 1, so ``H = 0``), and their log-odds are set to the matching bound so that the
  belief stays continuous if a cell were ever forgotten.  Predictions over them are ignored.
* **K samples per prediction step** (a sampling predictor; K = 1 is the paper's setting):
  ``samples="mean"`` (default) averages the K samples into one occupancy probability
  ``q_bar`` (the fraction of samples predicting occupied, for binary samples) and applies
  that as **one** observation, so the update rate per prediction step, and hence the time
  scale of the paper, is kept whatever K is, and disagreement among the samples shows up as
  ``q_bar`` near 0.5 (little evidence).  ``samples="each"`` treats every sample as an
  independent observation (the K increments are summed before clamping): K agreeing samples
  move the belief K times as far in one step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from genexplore.config import check_choice, check_positive
from genexplore.errors import InputError
from genexplore.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, _check_cells

SAMPLE_RULES = ("mean", "each")


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class EntropyConfig:
    """Parameters of the generative-entropy belief update (see the module docstring)."""

    p_hit: float = 0.7
    p_miss: float = 0.3
    prior: float = 0.5
    saturation_logodds: float = 3.5
    samples: str = "mean"

    def __post_init__(self) -> None:
        for name in ("p_hit", "p_miss", "prior"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 < value < 1.0):
                raise InputError(f"{name} must be in the open interval (0, 1), got {value!r}")
        if not self.p_hit > self.p_miss:
            raise InputError(
                f"p_hit must be greater than p_miss (a predicted-occupied cell must be evidence "
                f"for occupancy), got p_hit={self.p_hit!r}, p_miss={self.p_miss!r}"
            )
        check_positive("saturation_logodds", self.saturation_logodds)
        if not math.isfinite(self.saturation_logodds):
            raise InputError(f"saturation_logodds must be finite, got {self.saturation_logodds!r}")
        if abs(_logit(self.prior)) >= self.saturation_logodds:
            raise InputError(
                f"prior {self.prior!r} lies outside the saturation bound "
                f"(|logit(prior)| must be < saturation_logodds={self.saturation_logodds!r})"
            )
        check_choice("samples", self.samples, SAMPLE_RULES)


def binary_entropy_bits(p: np.ndarray) -> np.ndarray:
    """``-p log2 p - (1-p) log2 (1-p)`` elementwise, with ``0 log 0 = 0`` (so H(0) = H(1) = 0)."""
    p = np.asarray(p, dtype=np.float64)
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(np.where(p > 0, p * np.log2(p), 0.0) + np.where(q > 0, q * np.log2(q), 0.0))
    return np.maximum(h, 0.0)


def logodds_entropy_bits(logodds: np.ndarray) -> np.ndarray:
    """Binary entropy (bits) of ``p = sigmoid(l)`` straight from the log-odds ``l``.

    With ``a = |l|`` and ``e = exp(-a)``: ``H = log(1 + e) + a e / (1 + e)`` nats, which needs
    one ``exp`` and one ``log1p`` and is exact for any finite ``l``.
    """
    a = np.abs(logodds, dtype=np.float64)
    e = np.exp(-a)
    h = np.log1p(e)
    h += a * e / (1.0 + e)
    h *= 1.0 / math.log(2.0)
    return h


class GenerativeEntropy:
    """The per-cell occupancy belief over the whole map and its binary entropy (bits).

    ``update`` is called once per prediction step with that step's predictions and the current
    observed map; ``belief`` and ``entropy`` are float64 ``[H, W]`` arrays (read-only).
    """

    def __init__(self, shape: tuple[int, int], config: EntropyConfig | None = None):
        try:
            h, w = (int(v) for v in shape)
        except (TypeError, ValueError):
            raise InputError(f"shape must be (rows, cols), got {shape!r}") from None
        if h < 1 or w < 1:
            raise InputError(f"shape must be positive (rows, cols), got {shape!r}")
        self.shape = (h, w)
        self.config = config if config is not None else EntropyConfig()
        self._prior_logodds = _logit(self.config.prior)
        self._bound = float(self.config.saturation_logodds)
        self.reset()

    def reset(self) -> None:
        """Forget everything: belief back to the prior, nothing observed, no steps taken."""
        self._logodds = np.full(self.shape, self._prior_logodds, dtype=np.float64)
        self._observed = np.zeros(self.shape, dtype=np.uint8)  # CellState of pinned cells
        self.n_updates = 0
        self._belief: np.ndarray | None = None
        self._entropy: np.ndarray | None = None

    # -- update ---------------------------------------------------------------------------
    def _increment(self, q: np.ndarray) -> np.ndarray:
        """Log-odds increment of one observation with predicted occupancy probability ``q``."""
        c = self.config
        s = q * q.dtype.type(c.p_hit - c.p_miss) + q.dtype.type(c.p_miss)
        return np.log(s / (1 - s)) - q.dtype.type(self._prior_logodds)

    def update(self, predictions: np.ndarray, observed_cells: np.ndarray | OccupancyGrid) -> None:
        """Fold one prediction step into the belief.

        ``predictions``: ``[H, W]`` or ``[K, H, W]`` occupancy probabilities in ``[0, 1]``
        (binary predictions as 0/1, bool or float).  ``observed_cells``: the current observed
        map (``uint8`` :class:`~genexplore.grid.CellState` array or an ``OccupancyGrid``); its
        known cells are pinned to the observation.
        """
        obs = observed_cells.cells if isinstance(observed_cells, OccupancyGrid) else observed_cells
        _check_cells(obs, "observed_cells")
        if obs.shape != self.shape:
            raise InputError(f"observed_cells shape {obs.shape} differs from belief shape {self.shape}")
        pred = np.asarray(predictions)
        if pred.ndim == 2:
            pred = pred[None]
        if pred.ndim != 3 or pred.shape[1:] != self.shape or pred.shape[0] < 1:
            raise InputError(
                f"predictions must be [H, W] or [K, H, W] with (H, W) = {self.shape}, "
                f"got shape {np.asarray(predictions).shape}"
            )
        if pred.dtype == np.bool_:
            pred = pred.astype(np.float32)
        elif not np.issubdtype(pred.dtype, np.number):
            raise InputError(f"predictions must be numeric or bool, got dtype {pred.dtype}")
        lo, hi = float(pred.min()), float(pred.max())
        if not (0.0 <= lo and hi <= 1.0):  # also refuses NaN
            raise InputError(
                f"predictions must be occupancy probabilities in [0, 1], got values in [{lo}, {hi}]"
            )
        k = pred.shape[0]
        if self.config.samples == "mean" or k == 1:
            q = pred[0] if k == 1 else pred.mean(axis=0, dtype=np.float64)
            inc = self._increment(np.asarray(q, dtype=np.float64))
        else:  # "each": K independent observations (float32 logs: 6x faster, error < 1e-6)
            inc = self._increment(pred.astype(np.float32, copy=False)).sum(axis=0, dtype=np.float64)
        lo_b = self._logodds
        lo_b += inc
        np.clip(lo_b, -self._bound, self._bound, out=lo_b)
        self._pin(obs)
        self.n_updates += 1

    def _pin(self, obs: np.ndarray) -> None:
        self._observed = obs.copy()
        np.copyto(self._logodds, self._bound, where=obs == OCCUPIED)
        np.copyto(self._logodds, -self._bound, where=obs == FREE)
        self._belief = None
        self._entropy = None

    # -- read out -------------------------------------------------------------------------
    @property
    def belief(self) -> np.ndarray:
        """Occupancy probability per cell: in (0, 1) for unknown cells, 0 or 1 for observed ones."""
        if self._belief is None:
            b = 1.0 / (1.0 + np.exp(-self._logodds))
            np.copyto(b, 1.0, where=self._observed == OCCUPIED)
            np.copyto(b, 0.0, where=self._observed == FREE)
            b.flags.writeable = False
            self._belief = b
        return self._belief

    @property
    def entropy(self) -> np.ndarray:
        """Generative entropy in bits per cell, in [0, 1]; exactly 0 on observed cells."""
        if self._entropy is None:
            h = logodds_entropy_bits(self._logodds)
            np.copyto(h, 0.0, where=self._observed != UNKNOWN)
            h.flags.writeable = False
            self._entropy = h
        return self._entropy

    @property
    def saturated_entropy_bits(self) -> float:
        """The lowest entropy an unobserved cell can reach (the belief at the bound)."""
        return float(logodds_entropy_bits(np.array(self._bound)))
