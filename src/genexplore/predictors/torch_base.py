"""Shared plumbing for the torch-based predictor families (torch is imported lazily).

A :class:`TorchPredictor` owns one ``torch.nn.Module`` (``self.model``, built by
:meth:`build_model` from the config), and provides device/dtype handling, generator
conversion, weight loading with clear mismatch errors, and the training hooks that the generic
trainer (:mod:`genexplore.predictors.train`) calls:

* :meth:`training_loss` ``(batch, generator) -> loss`` or ``(loss, {name: float})``: the loss
  of one batch (the batch format is documented in :mod:`genexplore.predictors.data`; tensors
  are already on ``self.device``; the trainer wraps the call in bf16 autocast when asked, so
  compute the final reduction in float32).  ``generator`` is a ``torch.Generator`` on the
  training device whose state the trainer checkpoints: draw all training noise from it.
* :meth:`training_stages` / :meth:`set_training_stage` / :meth:`trainable_parameters`: a
  family that trains in stages (e.g. an autoencoder first, then a latent denoiser) lists its
  stage names; the trainer (``TrainConfig.stage``) selects one before building the optimizer,
  which then updates only :meth:`trainable_parameters`.  A later stage starts from the earlier
  stage's weights with ``train(..., init_from=<earlier run>/final)``.
* :meth:`training_card` extra facts for the model card (optional).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from genexplore.core.config import check_int
from genexplore.core.errors import InputError
from genexplore.predictors.base import MapPredictor


def torch_generator(generator: Any, device: str = "cpu"):
    """A ``torch.Generator`` from None, an int seed, a numpy Generator or a torch Generator.

    A numpy ``Generator`` is consumed once (one 63-bit draw), so results stay a pure function
    of the caller's generator state.
    """
    import torch

    if isinstance(generator, torch.Generator):
        return generator
    g = torch.Generator(device=device)
    if generator is None:
        g.seed()
    elif isinstance(generator, np.random.Generator):
        g.manual_seed(int(generator.integers(0, 2**63 - 1)))
    elif isinstance(generator, (int, np.integer)):
        g.manual_seed(int(generator))
    else:
        raise InputError(
            "generator must be None, an int seed, a numpy.random.Generator or a "
            f"torch.Generator, got {type(generator).__name__}"
        )
    return g


class TorchPredictor(MapPredictor):
    """A predictor backed by one torch module."""

    #: Inference backends the family's ``_inpaint`` runs (see
    #: :mod:`genexplore.predictors.backends`); families that export nothing run torch only.
    backends: tuple[str, ...] = ("torch",)
    #: Run the torch backend's inference through :meth:`run_traced` (families opt in by
    #: calling it; False runs every module eagerly, e.g. to debug a family).
    trace_inference: bool = True

    def __init__(self, config: Any, *, device: str = "cpu", seed: int | None = None,
                 backend: str = "torch") -> None:
        """``seed`` makes the weight initialisation reproducible without touching torch's
        global random state (it is drawn inside ``torch.random.fork_rng``).

        ``backend``: ``"torch"`` (default: the module itself), or ``"onnx"`` / ``"openvino"``
        to run inference through ONNX Runtime or OpenVINO on the CPU
        (:mod:`genexplore.predictors.backends`; the ``fast`` extra).  The converted graph is
        built from the loaded weights the first time the predictor runs and rebuilt after
        :meth:`load_state_dict` (weights changed in place, e.g. by an optimizer, need
        :meth:`reset_backend`); training always uses the torch module."""
        import torch

        from genexplore.predictors.backends import check_backend, require_backend

        super().__init__(config)
        self.device = str(device)
        self.backend = check_backend(backend)
        if self.backend not in self.backends:
            raise InputError(f"backend {self.backend!r} is not available for predictor "
                             f"{self.name!r}; it runs: {', '.join(self.backends)}")
        if self.backend != "torch":
            if self.device != "cpu":
                raise InputError(f"backend {self.backend!r} runs on the CPU; got device "
                                 f"{self.device!r} (use backend='torch' on an accelerator)")
            require_backend(self.backend)
        self._exported: dict[str, Any] = {}
        if seed is None:
            model = self.build_model()
        else:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(check_int("seed", seed, 0, 2**63 - 1))
                model = self.build_model()
        self.model = model.to(self.device)
        self.model.eval()
        self.training_stage = self.training_stages()[0]

    # -- to implement -----------------------------------------------------------------------
    def build_model(self):  # pragma: no cover - abstract in spirit
        raise NotImplementedError

    def training_loss(self, batch: dict[str, Any], generator: Any = None):
        """The loss for one batch (dict of tensors; see :mod:`genexplore.predictors.data`)."""
        raise NotImplementedError(f"{self.name} is not trainable with the generic trainer")

    def training_stages(self) -> tuple[str, ...]:
        """Names of the training stages, in order (one stage, ``"main"``, by default)."""
        return ("main",)

    def set_training_stage(self, stage: str) -> None:
        """Select the stage that :meth:`training_loss` and :meth:`trainable_parameters` use."""
        stages = self.training_stages()
        if stage not in stages:
            raise InputError(
                f"unknown training stage {stage!r} for {self.name!r}; allowed: {', '.join(stages)}"
            )
        self.training_stage = stage

    def trainable_parameters(self):
        """The parameters the optimizer updates in the current stage (default: all)."""
        return [p for p in self.model.parameters() if p.requires_grad]

    def training_card(self) -> dict[str, Any]:
        """Extra facts for the model card (e.g. parameter counts per part)."""
        return {"parameters": self.n_parameters()}

    # -- helpers ----------------------------------------------------------------------------
    def parameters(self):
        return self.model.parameters()

    def n_parameters(self) -> int:
        return int(sum(p.numel() for p in self.model.parameters()))

    def state_dict(self) -> dict[str, Any]:
        return dict(self.model.state_dict())

    def load_state_dict(self, state: dict[str, Any]) -> None:
        own = self.model.state_dict()
        missing = sorted(set(own) - set(state))
        unexpected = sorted(set(state) - set(own))
        wrong = sorted(
            k for k in set(own) & set(state) if tuple(own[k].shape) != tuple(state[k].shape)
        )
        if missing or unexpected or wrong:
            parts = []
            if missing:
                parts.append(f"{len(missing)} missing (e.g. {missing[0]})")
            if unexpected:
                parts.append(f"{len(unexpected)} unexpected (e.g. {unexpected[0]})")
            if wrong:
                k = wrong[0]
                parts.append(
                    f"{len(wrong)} of another shape (e.g. {k}: {tuple(state[k].shape)} vs "
                    f"{tuple(own[k].shape)})"
                )
            raise InputError(f"{self.name} weights do not match its config: " + "; ".join(parts))
        self.model.load_state_dict(state, strict=True)
        self.reset_backend()  # graphs converted from the old weights

    def reset_backend(self) -> None:
        """Drop the converted graphs: the next prediction converts the current weights."""
        self._exported.clear()

    def run_traced(self, key: str, module: Any, *inputs: Any):
        """``module(*inputs)`` through a TorchScript trace of ``module`` (inference only).

        Running a module eagerly costs a Python call per submodule and per tensor operation,
        which on a CPU is a large share of a small network's time (about 45 % of the shipped
        ``lama``'s on one core); the trace (``torch.jit.trace``) records the same ATen calls
        once and replays them without Python.  The outputs are bit-identical to eager mode
        here (the same kernels in the same order; ``tests/predictors/test_lama.py`` checks
        it), so trial logs do not change.  The trace shares ``module``'s parameter tensors,
        so in-place weight updates reach it.  It is kept per ``key`` and per input shape
        without the batch dimension (the first call traces, about a second for ``lama``;
        the recorded graph takes any batch size, which the same tests check for a batch other
        than the traced one) and dropped by :meth:`reset_backend`.  Eager mode is used instead when
        :attr:`trace_inference` is
        off, on a non-CPU device, or while ``module`` is in training mode."""
        import warnings

        import torch

        if not self.trace_inference or self.device != "cpu" or module.training:
            return module(*inputs)
        cache_key = ("trace", key, tuple(tuple(t.shape[1:]) for t in inputs))
        traced = self._exported.get(cache_key)
        if traced is None:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore")  # TracerWarnings about Python-side shape use
                traced = torch.jit.trace(module, tuple(inputs), check_trace=False)
            self._exported[cache_key] = traced
        return traced(*inputs)

    def run_exported(self, key: str, build: Any, *inputs: Any):
        """``build()(*inputs)`` through the chosen non-torch backend, as a float32 tensor.

        ``build`` returns the torch module to convert; it is called (and the module converted
        from its current weights) once per ``key``, on the first call.  ``inputs`` are CPU
        tensors, batch first (the batch size may change between calls)."""
        import torch

        from genexplore.predictors.backends import ExportedModule

        arrays = [t.detach().float().cpu().numpy() for t in inputs]
        exported = self._exported.get(key)
        if exported is None:
            exported = ExportedModule(build(), arrays, self.backend)
            self._exported[key] = exported
        return torch.from_numpy(exported(*arrays))

    def to_tensor(self, array: np.ndarray):
        import torch

        return torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32)).to(self.device)
