"""Optional inference backends: run a predictor's torch network in ONNX Runtime or OpenVINO.

Torch stays the training framework and the default (``backend="torch"``: the module itself,
eagerly).  ``backend="onnx"`` or ``"openvino"`` converts the module **from its loaded weights**
(the shipped ``model.safetensors``, never a graph file supplied by the user) the first time the
predictor runs, and then calls the converted graph with numpy arrays:

* ``onnx``: ``torch.onnx.export(..., dynamo=True)`` with a dynamic batch axis, run by an ONNX
  Runtime ``InferenceSession`` on the CPU.  The export is slow (tens of seconds for ``lama`` on
  a shared 2-core CPU: it traces the module with ``torch.export`` and optimises the graph), so
  the exported bytes are kept in the user cache folder (:func:`cache_dir`) under a name that is
  the SHA-256 of everything they depend on (:func:`cache_key`: module class and layout, every
  weight and buffer, input shapes, the torch, onnx and onnxscript versions and
  :data:`_EXPORT_VERSION`), beside a ``.tag`` file (see "The cache's threat model").  A cached
  file is used only when its tag matches; otherwise it is rebuilt and replaced atomically.  An
  ONNX file is a protobuf graph (no pickled objects: loading it runs no Python code).
* ``openvino``: ``openvino.convert_model`` straight from the torch module (a few seconds, not
  cached), compiled once per batch size for the CPU in float32 (``INFERENCE_PRECISION_HINT``:
  the CPU plugin would otherwise pick bf16 on CPUs that have it, which changes outputs).

Both use as many threads as torch does (``torch.get_num_threads()`` when the graph is built),
so ``torch.set_num_threads(1)`` keeps them on one core too.  The packages come with the
``fast`` extra (``pip install 'genexplore[fast]'``); without them choosing the backend raises
:class:`~genexplore.core.errors.InputError` saying so.  ``docs/predictors.md`` has the measured
speed and the largest difference of the probabilities from torch eager.

The cache's threat model.  The cache folder may be writable by others (a shared or synced
``~/.cache``, a ``$GENEXPLORE_CACHE_DIR`` on a group folder) or damaged; a checksum stored
beside an entry proves nothing then, since whoever swaps the graph recomputes it (a different
valid graph would run silently, its probabilities wrong).  So an entry's tag is an HMAC-SHA256
of its name (:func:`cache_key`: the weights and the exporter) and its bytes, under a secret of
32 random bytes that only the user can read: ``cache.key`` in :func:`key_dir` (the user's config
folder, not the cache), created on first use with mode 0600 in a folder of mode 0700.  A
writer of the cache folder who cannot read that file cannot make a tag genexplore accepts, and
an entry moved to another name fails too; at most it makes genexplore export again.  The secret
is not used (and the cache neither, the graph exported every time, with a warning) when its
folder is not the user's or is writable by group or others, or when the file is not a regular
file of the user's with no group or other permissions.  Someone who can read the user's files
(root, the user) is outside this model.  Entries are read as regular files of at most
:data:`MAX_GRAPH_BYTES` (a fifo or ``/dev/zero`` in the cache is refused, never read).
"""

from __future__ import annotations

import hashlib
import hmac
import importlib
import json
import os
import secrets
import stat
import warnings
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
#: Largest cached graph read (bytes); the shipped models' graphs are a few MB to a few hundred.
MAX_GRAPH_BYTES = 1 << 31
KEY_NAME = "cache.key"
_KEY_BYTES = 32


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


def key_dir() -> Path:
    """Where the cache's secret is kept (module docstring, "threat model"):
    ``$XDG_CONFIG_HOME/genexplore`` (``~/.config/genexplore`` when unset), not the cache."""
    xdg = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(xdg) / "genexplore"


def _owned_by_user(st: os.stat_result) -> bool:
    return not hasattr(os, "getuid") or st.st_uid == os.getuid()


def _untrusted(reason: str) -> None:
    warnings.warn(f"ONNX graph cache not used: {reason}; the graph is exported afresh",
                  stacklevel=3)
    return None


def cache_secret() -> bytes | None:
    """The user's cache secret (created on first use), or None (with a warning) when it
    cannot be trusted (module docstring, "threat model")."""
    folder = key_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = os.stat(folder)
    except OSError as exc:
        return _untrusted(f"its key folder {folder} cannot be made ({exc.strerror})")
    if not _owned_by_user(st) or st.st_mode & 0o022:
        return _untrusted(f"its key folder {folder} is not yours or is writable by others")
    path = folder / KEY_NAME
    if not os.path.lexists(path):
        tmp = folder / f".{KEY_NAME}.{secrets.token_hex(8)}"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.write(fd, secrets.token_bytes(_KEY_BYTES))
        finally:
            os.close(fd)
        try:
            os.link(tmp, path)  # never replaces a key another process made meanwhile
        except FileExistsError:
            pass
        finally:
            os.unlink(tmp)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        return _untrusted(f"its key {path} cannot be opened ({exc.strerror})")
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or not _owned_by_user(st) or st.st_mode & 0o077:
            return _untrusted(f"its key {path} is not a regular file of yours readable by you alone")
        key = os.read(fd, _KEY_BYTES + 1)
    finally:
        os.close(fd)
    if len(key) != _KEY_BYTES:
        return _untrusted(f"its key {path} is not {_KEY_BYTES} bytes long")
    return key


def cache_key(module: Any, input_shapes: list[tuple[int, ...]]) -> str:
    """The name of a module's cache entry: :func:`module_digest` and the exporter's
    versions (onnx, onnxscript)."""
    from importlib.metadata import PackageNotFoundError, version

    versions = {}
    for package in ("onnx", "onnxscript"):
        try:
            versions[package] = version(package)
        except PackageNotFoundError:
            versions[package] = None
    head = json.dumps({"module": module_digest(module, input_shapes), **versions}, sort_keys=True)
    return hashlib.sha256(head.encode()).hexdigest()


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


def _tag(secret: bytes, name: str, data: bytes) -> str:
    return hmac.new(secret, name.encode() + b"\0" + data, hashlib.sha256).hexdigest()


def _read_cached(path: Path, secret: bytes) -> bytes | None:
    """The bytes of a cache entry whose ``.tag`` is their HMAC under ``secret``, else None
    (also for anything that is not a regular file of at most :data:`MAX_GRAPH_BYTES`)."""
    from genexplore.core.fileio import read_bounded

    tag_path = path.with_name(path.name + ".tag")
    try:
        tag = read_bounded(tag_path, "ONNX cache tag", 256).decode("ascii", "replace").strip()
        data = read_bounded(path, "ONNX cache entry", MAX_GRAPH_BYTES)
    except (OSError, InputError):
        return None
    if not hmac.compare_digest(tag, _tag(secret, path.stem, data)):
        return None
    return data


def _write_cached(path: Path, data: bytes, secret: bytes) -> None:
    from genexplore.core.fileio import atomic_path, atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)
    atomic_write_text(path.with_name(path.name + ".tag"), _tag(secret, path.stem, data) + "\n")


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
        secret = cache_secret() if use_cache else None
        if secret is not None:
            key = cache_key(module, [tuple(e.shape) for e in examples])
            path = cache_dir() / "onnx" / f"{key}.onnx"
            data = _read_cached(path, secret)
        if data is None:
            data = self._onnx_bytes(module, examples)
            if path is not None and secret is not None:
                _write_cached(path, data, secret)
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
