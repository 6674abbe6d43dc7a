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

Uncertainty signals, chosen by name
-----------------------------------
Measured on the shipped deterministic ``lama`` (each signal scored as a detector of the
prediction's wrong cells, as :mod:`genexplore.experiment.uncertainty` scores a run), the
saturating belief above
collapses: most cells, wrong or right, sit at the saturation floor, and as a detector of
"this unknown cell is wrong in the latest prediction" it is barely better than the distance
to the nearest observed cell, while the predictor's own per-step entropy is far better.  So
the belief is one of several **signals** with one interface (:class:`UncertaintySignal`:
``update(predictions, observed_cells, *, truth_cells=None)``, ``entropy`` in bits, 0 on
observed cells, ``reset()``), chosen by name (``SignalConfig.signal``,
:func:`make_signal`, :func:`available_signals`) from :data:`SIGNALS`, a
:class:`~genexplore.core.registry.Registry` like those of the predictors and the rewards:
:func:`register_signal` adds one for this process (a taken name is refused unless
``replace=True``) and installed packages add signals through the entry-point group
:data:`ENTRY_POINT_GROUP` (built-in names win).  The built-in signals are:

* ``paper``: :class:`GenerativeEntropy`, the belief above, unchanged (the default, so the
  literal reproduction stays as it was).
* ``predictive``: the binary entropy of the latest (sample-mean) predicted probability.
* ``stream``: the paper's idea without the collapse: an exponentially decaying mean of the
  stream of predicted probabilities, with time constant ``stream_tau_steps`` **in prediction
  steps** (4 steps = 10 s at the paper's 2.5 s period), and its binary entropy.  A cell whose
  prediction keeps flipping stays near 0.5 (uncertain); a constant ``p = 0.3`` stays at
  ``H(0.3)`` instead of sinking to a floor.
* ``samples``: from K predictions of one step, the entropy of their mean (total) split into
  the expected entropy of the samples (aleatoric) and the mutual information (epistemic:
  total - aleatoric, the disagreement); ``samples_part`` picks which drives the signal.
* ``oracle``: the error of the latest prediction against the ground truth
  (``truth_cells``): a **ground-truth upper bound** for measuring how far a signal is from
  perfect, never a default and never available to a real robot.

``joint-box`` (:mod:`genexplore.uncertainty.joint`): the entropy of the K samples' outcome
groups in boxes of cells, given to the cells on which the groups differ (one building drawn by
some samples counts once).

One more is registered from above this layer: ``error-head``, a small CNN trained to estimate
the oracle's binary error from the observation and the prediction
(:mod:`genexplore.predictors.error_head`; a network with a checkpoint is a predictor's, so the
mission registers it, :mod:`genexplore.mission.config`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from genexplore.core.config import check_choice, check_instance, check_positive
from genexplore.core.errors import InputError
from genexplore.core.registry import Registry
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, _check_cells

SAMPLE_RULES = ("mean", "each")
#: The built-in signal names, in the order the registry lists them (``paper`` is the default);
#: :func:`available_signals` adds the registered plug-ins.
SIGNAL_NAMES = ("paper", "predictive", "stream", "samples", "oracle")
#: Installed packages add signals under this entry-point group, e.g. in their pyproject.toml:
#: ``[project.entry-points."genexplore.signals"] mine = "pkg.mod:MySignal"``.
ENTRY_POINT_GROUP = "genexplore.signals"
#: Signal name -> factory ``(shape, config) -> signal`` (a class; :func:`make_signal` builds
#: one).  The built-in classes are registered below their definitions, in :data:`SIGNAL_NAMES`'
#: order.
SIGNALS: Registry[Any] = Registry("signal", entry_point_group=ENTRY_POINT_GROUP)
#: Which part of the ``samples`` decomposition drives the signal.
SAMPLES_PARTS = ("total", "epistemic", "aleatoric")
#: How the ``oracle`` scores the latest prediction against the truth.
ORACLE_ERRORS = ("binary", "abs")


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class SignalConfig:
    """Which uncertainty signal, and its parameters (see the module docstring).

    ``signal``: a registered signal name (:func:`available_signals`; default ``"paper"``,
    today's belief).
    ``p_hit``, ``p_miss``, ``prior``, ``saturation_logodds``, ``samples``: the ``paper``
    belief.  ``stream_tau_steps``: time constant of the ``stream`` mean in prediction steps
    (the weight of a prediction decays by ``e`` every ``stream_tau_steps`` steps).
    ``samples_part``: ``"total"``, ``"epistemic"`` or ``"aleatoric"`` for ``samples``.
    ``oracle_error``: ``"binary"`` (1 where the thresholded prediction ``p >= 0.5`` differs
    from the truth, else 0) or ``"abs"`` (``|truth_occupied - p|``) for ``oracle``.
    """

    p_hit: float = 0.7
    p_miss: float = 0.3
    prior: float = 0.5
    saturation_logodds: float = 3.5
    samples: str = "mean"
    signal: str = "paper"
    stream_tau_steps: float = 4.0
    samples_part: str = "total"
    oracle_error: str = "binary"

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
        _check_signal_name(self.signal)
        check_positive("stream_tau_steps", self.stream_tau_steps)
        check_choice("samples_part", self.samples_part, SAMPLES_PARTS)
        check_choice("oracle_error", self.oracle_error, ORACLE_ERRORS)


def binary_entropy_bits(p: np.ndarray) -> np.ndarray:
    """``-p log2 p - (1-p) log2 (1-p)`` elementwise, with ``0 log 0 = 0`` (so H(0) = H(1) = 0)."""
    p = np.asarray(p, dtype=np.float64)
    # only the cells strictly between 0 and 1 need logarithms (on a mission map most cells are
    # observed, with p exactly 0 or 1); the others are 0
    h = np.zeros(p.shape)
    inner = (p > 0.0) & (p < 1.0)
    x = p[inner]
    q = 1.0 - x
    h[inner] = np.maximum(-(x * np.log2(x) + q * np.log2(q)), 0.0)
    return h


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


def _check_shape(shape) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise InputError(f"shape must be (rows, cols), got {shape!r}") from None
    if h < 1 or w < 1:
        raise InputError(f"shape must be positive (rows, cols), got {shape!r}")
    return h, w


def _check_update(predictions, observed_cells, shape: tuple[int, int]):
    """Validated ``(pred [K, H, W] numeric, obs uint8 [H, W])`` of one update (bool -> float32)."""
    obs = observed_cells.cells if isinstance(observed_cells, OccupancyGrid) else observed_cells
    _check_cells(obs, "observed_cells")
    if obs.shape != shape:
        raise InputError(f"observed_cells shape {obs.shape} differs from belief shape {shape}")
    pred = np.asarray(predictions)
    if pred.ndim == 2:
        pred = pred[None]
    if pred.ndim != 3 or pred.shape[1:] != shape or pred.shape[0] < 1:
        raise InputError(
            f"predictions must be [H, W] or [K, H, W] with (H, W) = {shape}, "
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
    return pred, obs


def _sample_mean(pred: np.ndarray) -> np.ndarray:
    """The K-sample mean probability as float64 ``[H, W]`` (for binary samples: the vote)."""
    if pred.shape[0] == 1:
        return np.asarray(pred[0], dtype=np.float64)
    return pred.mean(axis=0, dtype=np.float64)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class UncertaintySignal(ABC):
    """One per-cell uncertainty signal over the map (the interface every signal implements).

    ``update`` is called once per prediction step with that step's predictions (occupancy
    probabilities or binary samples, ``[H, W]`` or ``[K, H, W]``) and the current observed map;
    ``truth_cells`` (the true map) is read only by the ``oracle``.  ``entropy`` is float64
    ``[H, W]`` (read-only), in bits for every signal but the oracle (whose value is an error in
    ``[0, 1]``), and exactly 0 on observed cells.  Before the first update it is the
    signal's prior (1 bit for the entropy signals: nothing is known yet).
    """

    name: ClassVar[str] = ""

    def __init__(self, shape: tuple[int, int], config: SignalConfig | None = None):
        self.shape = _check_shape(shape)
        self.config = config if config is not None else SignalConfig(signal=self.name)
        self.reset()

    def reset(self) -> None:
        """Forget everything: back to the prior, nothing observed, no steps taken."""
        self._observed = np.zeros(self.shape, dtype=np.uint8)
        self.n_updates = 0
        self._entropy: np.ndarray | None = None
        self._reset_state()

    @abstractmethod
    def _reset_state(self) -> None:
        """Reset the signal's own state."""

    @abstractmethod
    def _fold(self, pred: np.ndarray, obs: np.ndarray, truth: np.ndarray | None) -> None:
        """Fold one validated step (``pred [K, H, W]`` in [0, 1], ``obs`` uint8) into the state."""

    @abstractmethod
    def _raw(self) -> np.ndarray:
        """The signal per cell (float64 ``[H, W]``) before observed cells are zeroed."""

    def update(self, predictions: np.ndarray, observed_cells: np.ndarray | OccupancyGrid, *,
               truth_cells: np.ndarray | OccupancyGrid | None = None) -> None:
        """Fold one prediction step into the signal (see the class docstring)."""
        pred, obs = _check_update(predictions, observed_cells, self.shape)
        truth = None
        if truth_cells is not None:
            truth = truth_cells.cells if isinstance(truth_cells, OccupancyGrid) else truth_cells
            _check_cells(truth, "truth_cells")
            if truth.shape != self.shape:
                raise InputError(f"truth_cells shape {truth.shape} differs from {self.shape}")
        self._fold(pred, obs, truth)
        self._observed = obs.copy()
        self.n_updates += 1
        self._entropy = None

    @property
    def entropy(self) -> np.ndarray:
        """The signal per cell, exactly 0 on observed cells (read-only float64 ``[H, W]``)."""
        if self._entropy is None:
            h = np.array(self._raw(), dtype=np.float64)
            np.copyto(h, 0.0, where=self._observed != UNKNOWN)
            self._entropy = _frozen(h)
        return self._entropy


class GenerativeEntropy:
    """The per-cell occupancy belief over the whole map and its binary entropy (bits).

    ``update`` is called once per prediction step with that step's predictions and the current
    observed map; ``belief`` and ``entropy`` are float64 ``[H, W]`` arrays (read-only).  This
    is the ``paper`` signal; it has the :class:`UncertaintySignal` interface (and is
    registered as one) but keeps its own arithmetic, unchanged.
    """

    name: ClassVar[str] = "paper"

    def __init__(self, shape: tuple[int, int], config: SignalConfig | None = None):
        self.shape = _check_shape(shape)
        self.config = config if config is not None else SignalConfig()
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

    def update(self, predictions: np.ndarray, observed_cells: np.ndarray | OccupancyGrid, *,
               truth_cells: np.ndarray | OccupancyGrid | None = None) -> None:
        """Fold one prediction step into the belief.

        ``predictions``: ``[H, W]`` or ``[K, H, W]`` occupancy probabilities in ``[0, 1]``
        (binary predictions as 0/1, bool or float).  ``observed_cells``: the current observed
        map (``uint8`` :class:`~genexplore.world.grid.CellState` array or an ``OccupancyGrid``); its
        known cells are pinned to the observation.  ``truth_cells`` is accepted for the common
        signal interface and ignored.
        """
        pred, obs = _check_update(predictions, observed_cells, self.shape)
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


class PredictiveEntropy(UncertaintySignal):
    """``predictive``: binary entropy (bits) of the latest sample-mean predicted probability.

    No memory: it is exactly what the predictor says about this step, so a calibrated
    predictor's ``p`` ranks its own likely errors (measured: far better than the belief at
    finding them, see the module docstring).
    """

    name = "predictive"

    def _reset_state(self) -> None:
        self.probability = np.full(self.shape, 0.5)

    def _fold(self, pred, obs, truth) -> None:
        self.probability = _sample_mean(pred)

    def _raw(self) -> np.ndarray:
        return binary_entropy_bits(self.probability)


class StreamEntropy(UncertaintySignal):
    """``stream``: binary entropy of an exponentially decaying mean of the predicted stream.

    ``m_n = (1 - a) m_{n-1} + a p_n`` with ``a = 1 - exp(-1 / stream_tau_steps)`` (the time
    constant in **prediction steps**), started from 0 and divided by ``1 - (1 - a)^n`` (the
    bias correction of Adam's moment estimates), so that ``m`` is the weighted mean of the
    predictions seen so far, not pulled towards an arbitrary prior: a constant ``p = 0.3``
    gives ``m = 0.3`` from the first step on, and a prediction flipping between 0 and 1
    keeps ``m`` near 0.5 (about 1 bit).  ``probability`` is ``m``; K samples enter as their
    mean.
    """

    name = "stream"

    def _reset_state(self) -> None:
        self._alpha = -math.expm1(-1.0 / float(self.config.stream_tau_steps))
        self._sum = np.zeros(self.shape)
        self._weight = 0.0

    def _fold(self, pred, obs, truth) -> None:
        keep = 1.0 - self._alpha
        self._sum *= keep
        self._sum += self._alpha * _sample_mean(pred)
        self._weight = keep * self._weight + self._alpha

    @property
    def probability(self) -> np.ndarray:
        """The decaying mean of the predicted probabilities (0.5 before the first step)."""
        if self._weight == 0.0:
            return np.full(self.shape, 0.5)
        return np.clip(self._sum / self._weight, 0.0, 1.0)

    def _raw(self) -> np.ndarray:
        return binary_entropy_bits(self.probability)


class SampleEntropy(UncertaintySignal):
    """``samples``: the entropy of the K-sample mean, split into aleatoric and epistemic parts.

    ``total = H(mean_k p_k)``, ``aleatoric = mean_k H(p_k)`` (what every sample is unsure
    of), ``epistemic = total - aleatoric`` (the mutual information between the map and the
    sample: the disagreement among the samples; >= 0 by concavity of H, and 0 for K = 1).
    The K samples may be draws of a sampler or the test-time augmentations of a
    deterministic model (:mod:`genexplore.predictors.augment`).  ``samples_part`` selects
    the part that is the signal; all three are exposed (0 on observed cells).
    """

    name = "samples"

    def _reset_state(self) -> None:
        self._parts = {"total": np.ones(self.shape), "aleatoric": np.ones(self.shape),
                       "epistemic": np.zeros(self.shape)}

    def _fold(self, pred, obs, truth) -> None:
        total = binary_entropy_bits(_sample_mean(pred))
        if pred.shape[0] == 1:
            aleatoric = total.copy()
        else:
            aleatoric = np.zeros(self.shape)
            for p in pred:  # one sample at a time keeps memory at one [H, W] float64
                aleatoric += binary_entropy_bits(p)
            aleatoric /= pred.shape[0]
        self._parts = {"total": total, "aleatoric": aleatoric,
                       "epistemic": np.maximum(total - aleatoric, 0.0)}

    def _part(self, name: str) -> np.ndarray:
        h = self._parts[name].copy()
        np.copyto(h, 0.0, where=self._observed != UNKNOWN)
        return _frozen(h)

    @property
    def total(self) -> np.ndarray:
        return self._part("total")

    @property
    def aleatoric(self) -> np.ndarray:
        return self._part("aleatoric")

    @property
    def epistemic(self) -> np.ndarray:
        return self._part("epistemic")

    def _raw(self) -> np.ndarray:
        return self._parts[self.config.samples_part]


class OracleError(UncertaintySignal):
    """``oracle``: the error of the latest prediction against the truth -- a ground-truth
    **upper bound**, for measuring how far a real signal is from perfect; never a default.

    ``oracle_error="binary"``: 1 where ``(p >= 0.5) != truth_occupied`` (p the sample mean),
    else 0; ``"abs"``: ``|truth_occupied - p|``.  Its value is an error in [0, 1], not bits.
    Every update needs ``truth_cells``.
    """

    name = "oracle"

    def _reset_state(self) -> None:
        self._error = np.ones(self.shape)

    def _fold(self, pred, obs, truth) -> None:
        if truth is None:
            raise InputError("the oracle signal needs truth_cells (it reads the ground truth)")
        p = _sample_mean(pred)
        occupied = truth == OCCUPIED
        if self.config.oracle_error == "binary":
            self._error = ((p >= 0.5) != occupied).astype(np.float64)
        else:
            self._error = np.abs(occupied - p)

    def _raw(self) -> np.ndarray:
        return self._error


for _cls in (GenerativeEntropy, PredictiveEntropy, StreamEntropy, SampleEntropy, OracleError):
    SIGNALS.register(_cls.name, _cls)
del _cls
# the joint entropy of the K samples per box (its module builds on this one, so it is a lazy entry)
SIGNALS.register("joint-box", "genexplore.uncertainty.joint:JointBoxEntropy")


def _check_signal_name(name: Any) -> None:
    """One :class:`InputError` line naming the field ``signal`` unless ``name`` is registered
    (the installed plug-ins are read only when ``name`` is not a registered one)."""
    if not (isinstance(name, str) and name in SIGNALS):
        check_choice("signal", name, SIGNALS.names())


#: The name this config had while the paper's generative entropy was the only signal (older
#: code and notebooks import it); a :class:`SignalConfig` configures any signal.
EntropyConfig = SignalConfig


def available_signals() -> tuple[str, ...]:
    """The signal names :func:`make_signal` accepts: the built-in ones (:data:`SIGNAL_NAMES`),
    then the registered plug-ins."""
    return SIGNALS.names()


def register_signal(name: str, factory: Callable[..., Any] | str, *, replace: bool = False) -> None:
    """Register ``factory`` under ``name`` so :func:`make_signal`, ``SignalConfig.signal``, the
    mission and the CLI accept it.

    ``factory(shape, config)`` returns the signal (usually a subclass of
    :class:`UncertaintySignal` with ``name`` set to ``name``): an object with
    ``update(predictions, observed_cells, *, truth_cells=None)``, ``reset()`` and ``entropy``
    (float64 ``[H, W]``, 0 on observed cells); ``config`` is the :class:`SignalConfig` with
    ``signal == name``.  ``factory`` may also be a lazy ``"module:attr"`` target.  A taken name
    (a built-in signal, or an earlier registration of another factory) is refused unless
    ``replace=True``; registering the same factory again is a no-op.
    """
    if not callable(factory) and not isinstance(factory, str):
        raise InputError(f"signal factory for {name!r} must be callable, got {type(factory).__name__}")
    SIGNALS.register(name, factory, replace=replace)


def make_signal(name: str | None, shape: tuple[int, int], config: SignalConfig | None = None):
    """The signal ``name`` (``None``: ``config.signal``) over a map of ``shape``.

    ``config`` supplies the parameters (default ``SignalConfig()``); its ``signal`` field is
    set to ``name`` so that the signal's config says what it is.
    """
    import dataclasses

    config = config if config is not None else SignalConfig()
    check_instance("config", config, SignalConfig)
    name = config.signal if name is None else name
    _check_signal_name(name)
    if config.signal != name:
        config = dataclasses.replace(config, signal=name)
    return SIGNALS.get(name)(shape, config)


UncertaintySignal.register(GenerativeEntropy)
