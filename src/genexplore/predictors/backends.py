"""Optional inference backends: run a predictor's torch network in ONNX Runtime or OpenVINO.

Torch stays the training framework and the default (``backend="torch"``: the module itself,
eagerly).  ``backend="onnx"`` or ``"openvino"`` converts the module **from its loaded weights**
(the shipped ``model.safetensors``, never a graph file supplied by the user) the first time the
predictor runs, and then calls the converted graph with numpy arrays:

* ``onnx``: ``torch.onnx.export(..., dynamo=True)`` with a dynamic batch axis, run by an ONNX
  Runtime ``InferenceSession`` on the CPU.  The export is slow (tens of seconds for ``lama`` on
  a shared 2-core CPU: it traces the module with ``torch.export`` and optimises the graph), so
  the exported bytes are kept in the user cache folder (:func:`cache_dir`) under a name that is
  the SHA-256 of everything they depend on (module class and layout, every weight and buffer,
  input shapes, torch version), beside a ``.sha256`` file with the digest of the bytes
  themselves.  A cached file is used only when both match; otherwise it is rebuilt and
  replaced atomically.  An ONNX file is a protobuf graph (no pickled objects: loading it runs
  no Python code), and a cache entry only ever holds a graph this module exported.
* ``openvino``: ``openvino.convert_model`` straight from the torch module (a few seconds, not
  cached), compiled once per batch size for the CPU in float32 (``INFERENCE_PRECISION_HINT``:
  the CPU plugin would otherwise pick bf16 on CPUs that have it, which changes outputs).

Both use as many threads as torch does (``torch.get_num_threads()`` when the graph is built),
so ``torch.set_num_threads(1)`` keeps them on one core too.  The packages come with the
``fast`` extra (``pip install 'genexplore[fast]'``); without them choosing the backend raises
:class:`~genexplore.core.errors.InputError` saying so.  ``docs/predictors.md`` has the measured
speed and the largest difference of the probabilities from torch eager.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.config import check_choice
from genexplore.core.errors import InputError

#: The inference backends a torch predictor accepts.
BACKENDS = ("torch", "onnx", "openvino")
#: Python packages each non-torch backend imports (all in the ``fast`` extra).
_PACKAGES = {"onnx": ("onnxruntime", "onnx", "onnxscript"), "openvino": ("openvino",)}
INSTALL_HINT = "pip install 'genexplore[fast]'"
#: Bumped when the export settings change, so old cache entries are not reused.
_EXPORT_VERSION = "1"


def check_backend(backend: Any) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else :class:`InputError`."""
    check_choice("backend", backend, BACKENDS)
    return str(backend)


def require_backend(backend: str) -> None:
    """Raise :class:`InputError` naming the missing package and the extra that installs it."""
    for package in _PACKAGES.get(check_backend(backend), ()):
        try:
            importlib.import_module(package)
        except ImportError:
            raise InputError(
                f"backend {backend!r} needs the Python package {package!r}, which is not "
                f"installed; install the extra with: {INSTALL_HINT} (or use backend='torch')"
            ) from None


def cache_dir() -> Path:
    """Where exported graphs are kept: ``$GENEXPLORE_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/genexplore`` (``~/.cache/genexplore`` when unset)."""
    root = os.environ.get("GENEXPLORE_CACHE_DIR")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "genexplore"


def module_digest(module: Any, input_shapes: list[tuple[int, ...]]) -> str:
    """SHA-256 of what an exported graph depends on: the module's class and layout (its
    ``repr``), every parameter and buffer (names, dtypes, shapes and bytes), the input shapes
    without the batch axis, the torch version and :data:`_EXPORT_VERSION`."""
    import torch

    h = hashlib.sha256()
    head = {"class": f"{type(module).__module__}.{type(module).__qualname__}",
            "repr": repr(module), "inputs": [list(s[1:]) for s in input_shapes],
            "torch": torch.__version__, "export": _EXPORT_VERSION}
    h.update(json.dumps(head, sort_keys=True).encode())
    for name, tensor in sorted(module.state_dict().items()):
        t = tensor.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _read_cached(path: Path) -> bytes | None:
    """The bytes of a cache entry whose ``.sha256`` matches them, else None."""
    digest_path = path.with_name(path.name + ".sha256")
    if not (path.is_file() and digest_path.is_file()):
        return None
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest() != digest_path.read_text().strip():
        return None
    return data


def _write_cached(path: Path, data: bytes) -> None:
    from genexplore.core.fileio import atomic_path, atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)
    atomic_write_text(path.with_name(path.name + ".sha256"), hashlib.sha256(data).hexdigest() + "\n")


class ExportedModule:
    """A torch module converted for ``backend`` (``"onnx"`` or ``"openvino"``).

    ``example_inputs``: one float32 numpy array per positional input, batch first (the batch
    axis may change between calls).  Calling it with numpy arrays returns the module's (first)
    output as a float32 numpy array.  ``use_cache=False`` skips the ONNX cache folder.
    """

    def __init__(self, module: Any, example_inputs: list[np.ndarray], backend: str, *,
                 use_cache: bool = True) -> None:
        import torch

        backend = check_backend(backend)
        if backend == "torch":
            raise InputError("ExportedModule is for backend 'onnx' or 'openvino'; torch runs "
                             "the module itself")
        require_backend(backend)
        self.backend = backend
        self.threads = max(1, int(torch.get_num_threads()))
        self.names = [f"input{i}" for i in range(len(example_inputs))]
        module = positional_module(module.eval())
        # the exporters trace the module: outside inference mode (its tensors cannot be traced)
        with torch.inference_mode(False), torch.no_grad():
            examples = tuple(torch.from_numpy(np.array(a, np.float32)) for a in example_inputs)
            if backend == "onnx":
                self._session = self._onnx_session(module, examples, use_cache)
            else:
                import openvino as ov

                self._ov_model = ov.convert_model(module, example_input=examples)
                self._ov_core = ov.Core()
                self._compiled: dict[tuple, Any] = {}

    # -- onnx -------------------------------------------------------------------------------
    def _onnx_bytes(self, module: Any, examples: tuple) -> bytes:
        import logging

        import torch

        batch = torch.export.Dim("batch", min=1, max=4096)
        dynamic = {name: {0: batch} for name in self.names}
        # the exporter logs a line per stage and warns about torchvision ops it skips
        level = logging.getLogger("torch.onnx").level
        logging.getLogger("torch.onnx").setLevel(logging.ERROR)
        try:
            program = torch.onnx.export(
                module, examples, dynamo=True, verbose=False,
                input_names=self.names, output_names=["output"],
                dynamic_shapes=(tuple(dynamic[n] for n in self.names),), report=False,
            )
        finally:
            logging.getLogger("torch.onnx").setLevel(level)
        return program.model_proto.SerializeToString()

    def _onnx_session(self, module: Any, examples: tuple, use_cache: bool):
        import onnxruntime as ort

        data = None
        path = None
        if use_cache:
            key = module_digest(module, [tuple(e.shape) for e in examples])
            path = cache_dir() / "onnx" / f"{key}.onnx"
            data = _read_cached(path)
        if data is None:
            data = self._onnx_bytes(module, examples)
            if path is not None:
                _write_cached(path, data)
        options = ort.SessionOptions()
        options.intra_op_num_threads = self.threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        return ort.InferenceSession(data, options, providers=["CPUExecutionProvider"])

    # -- openvino ---------------------------------------------------------------------------
    def _ov_compiled(self, shapes: tuple):
        compiled = self._compiled.get(shapes)
        if compiled is None:
            model = self._ov_model.clone()
            model.reshape({model.inputs[i]: list(s) for i, s in enumerate(shapes)})
            compiled = self._ov_core.compile_model(model, "CPU", {
                "INFERENCE_NUM_THREADS": self.threads, "NUM_STREAMS": 1,
                "PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": "f32",
            })
            self._compiled[shapes] = compiled
        return compiled

    def __call__(self, *arrays: np.ndarray) -> np.ndarray:
        arrays = [np.ascontiguousarray(a, dtype=np.float32) for a in arrays]
        if self.backend == "onnx":
            out = self._session.run(None, dict(zip(self.names, arrays)))[0]
        else:
            compiled = self._ov_compiled(tuple(a.shape for a in arrays))
            out = compiled(arrays)[compiled.outputs[0]]
        return np.asarray(out, dtype=np.float32)


def positional_module(module: Any):
    """``module`` wrapped so that its output is one tensor (diffusers modules return output
    dataclasses with a ``sample`` field, which the exporters do not take)."""
    import torch

    class Positional(torch.nn.Module):
        def __init__(self, inner: Any) -> None:
            super().__init__()
            self.inner = inner

        def forward(self, *args):
            out = self.inner(*args)
            return getattr(out, "sample", out)

    return Positional(module).eval()
