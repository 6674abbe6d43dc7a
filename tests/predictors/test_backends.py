"""The optional inference backends (ONNX Runtime, OpenVINO): validation, the missing extra,
the export cache, and outputs close to torch eager on tiny models."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from genexplore.core.errors import InputError
from genexplore.predictors import backends
from genexplore.predictors.lama import LamaConfig, LamaPredictor, inference_network, shift_sum_head
from genexplore.predictors.ldm import LatentDiffusionConfig, LatentDiffusionPredictor
from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN
from tests.helpers.predictors import TINY_LAMA

#: Largest |p_backend - p_torch| accepted (the shipped models measure 1e-6 to 2e-5).
TOLERANCE = 1e-4
TINY_LDM = dict(resolution=16, max_scale=2.0, vae_block_out_channels=(8, 16),
                vae_norm_num_groups=4, unet_block_out_channels=(16, 32), unet_norm_num_groups=8,
                num_inference_steps=2)


def _cells(side: int) -> np.ndarray:
    cells = np.full((side, side), UNKNOWN, np.uint8)
    cells[: side // 2] = FREE
    cells[2:5, 3: side // 2] = OCCUPIED
    return cells


@pytest.mark.parametrize("bad", ["tensorrt", "ONNX", 3, None, ["onnx"]])
def test_unknown_backend_is_refused_with_the_allowed_names(bad):
    with pytest.raises(InputError, match="backend.*allowed: torch, onnx, openvino"):
        LamaPredictor(LamaConfig(**TINY_LAMA), backend=bad)


def test_missing_extra_says_how_to_install_it(monkeypatch):
    real = backends.importlib.import_module

    def no_onnxruntime(name, *args):
        if name == "onnxruntime":
            raise ImportError("No module named 'onnxruntime'")
        return real(name, *args)

    monkeypatch.setattr(backends.importlib, "import_module", no_onnxruntime)
    with pytest.raises(InputError, match=r"onnxruntime.*genexplore\[fast\]"):
        LamaPredictor(LamaConfig(**TINY_LAMA), backend="onnx")
    # the torch backend needs nothing extra
    assert LamaPredictor(LamaConfig(**TINY_LAMA)).backend == "torch"


def test_families_that_export_nothing_refuse_other_backends():
    from genexplore.predictors.repaint import RePaintConfig, RePaintPredictor

    cfg = RePaintConfig(resolution=16, max_scale=4.0, block_out_channels=(8, 16),
                        norm_num_groups=4, num_inference_steps=4, jump_length=2, jump_n_sample=2)
    with pytest.raises(InputError, match="not available for predictor 'repaint'"):
        RePaintPredictor(cfg, backend="onnx")


def test_exported_backends_run_on_the_cpu_only():
    with pytest.raises(InputError, match="runs on the CPU"):
        LamaPredictor(LamaConfig(**TINY_LAMA), backend="openvino", device="cuda")


def test_shift_sum_head_equals_the_convolution():
    torch.manual_seed(0)
    conv = torch.nn.Conv2d(6, 1, 7, padding=3, padding_mode="reflect")
    x = torch.randn(3, 6, 20, 24)
    with torch.no_grad():
        assert torch.allclose(shift_sum_head(conv)(x), conv(x), atol=1e-5)
    with pytest.raises(InputError):
        shift_sum_head(torch.nn.Conv2d(6, 2, 7, padding=3, padding_mode="reflect"))


def test_inference_network_matches_and_leaves_the_model_alone(tiny_lama):
    net = tiny_lama.model
    before = {k: v.clone() for k, v in net.state_dict().items()}
    fast = inference_network(net)
    image, mask = torch.rand(2, 1, 32, 32), (torch.rand(2, 1, 32, 32) > 0.5).float()
    with torch.no_grad():
        assert torch.allclose(fast(image, mask), net(image, mask), atol=1e-4)
    assert type(net.head) is torch.nn.Conv2d
    assert all(torch.equal(before[k], v) for k, v in net.state_dict().items())


def test_digest_follows_the_weights_and_the_input_shape(tiny_lama):
    net = tiny_lama.model
    d0 = backends.module_digest(net, [(1, 1, 32, 32)])
    assert d0 == backends.module_digest(net, [(7, 1, 32, 32)])  # the batch axis is free
    assert d0 != backends.module_digest(net, [(1, 1, 64, 64)])
    with torch.no_grad():
        net.head.bias.add_(1e-3)
    assert d0 != backends.module_digest(net, [(1, 1, 32, 32)])


@pytest.fixture
def key_home(tmp_path, monkeypatch):
    """The cache's secret in a private folder of the test (never the user's own)."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv("GENEXPLORE_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "config" / "genexplore"


def test_cache_entry_is_used_only_when_its_tag_matches(key_home, tmp_path):
    import hashlib

    secret = backends.cache_secret()
    assert len(secret) == 32 and backends.cache_secret() == secret  # made once, then kept
    assert (key_home / backends.KEY_NAME).stat().st_mode & 0o777 == 0o600
    assert key_home.stat().st_mode & 0o777 == 0o700
    path = tmp_path / "onnx" / "abc.onnx"
    backends._write_cached(path, b"graph bytes", secret)
    assert backends._read_cached(path, secret) == b"graph bytes"
    # another graph with its digest recomputed, as a writer of the cache folder could
    path.write_bytes(b"other graph")
    for forged in (hashlib.sha256(b"other graph").hexdigest(),
                   backends._tag(b"\0" * 32, "abc", b"other graph")):
        path.with_name("abc.onnx.tag").write_text(forged + "\n")
        assert backends._read_cached(path, secret) is None
    # a whole entry moved under another entry's name
    backends._write_cached(tmp_path / "onnx" / "def.onnx", b"graph of def", secret)
    for suffix in ("", ".tag"):
        (tmp_path / "onnx" / f"abc.onnx{suffix}").write_bytes(
            (tmp_path / "onnx" / f"def.onnx{suffix}").read_bytes())
    assert backends._read_cached(path, secret) is None
    assert backends._read_cached(tmp_path / "missing.onnx", secret) is None
    import os
    os.mkfifo(tmp_path / "onnx" / "fifo.onnx")  # refused from its type, never opened blocking
    (tmp_path / "onnx" / "fifo.onnx.tag").write_text("0" * 64)
    assert backends._read_cached(tmp_path / "onnx" / "fifo.onnx", secret) is None


@pytest.mark.parametrize("what", ["folder open to others", "key readable by others", "key a symlink"])
def test_an_untrusted_secret_is_not_used(key_home, what):
    import os

    assert backends.cache_secret() is not None
    key = key_home / backends.KEY_NAME
    if what == "folder open to others":
        key_home.chmod(0o777)
    elif what == "key readable by others":
        key.chmod(0o644)
    else:
        key.rename(key_home / "real")
        os.symlink(key_home / "real", key)
    with pytest.warns(UserWarning, match="ONNX graph cache not used"):
        assert backends.cache_secret() is None


def test_the_cache_key_follows_the_weights_and_the_exporter(tiny_lama, monkeypatch):
    from importlib import metadata

    k0 = backends.cache_key(tiny_lama.model, [(1, 1, 32, 32)])
    real = metadata.version
    monkeypatch.setattr(metadata, "version",
                        lambda name: "0.0-other" if name == "onnxscript" else real(name))
    assert backends.cache_key(tiny_lama.model, [(1, 1, 32, 32)]) != k0


def test_loading_weights_drops_converted_graphs(tiny_lama):
    tiny_lama._exported["network"] = object()
    tiny_lama.load_state_dict(tiny_lama.state_dict())
    assert tiny_lama._exported == {}


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["onnx", "openvino"])
def test_lama_backend_outputs_close_to_torch_eager(backend, tmp_path, monkeypatch, key_home):
    pytest.importorskip("onnxruntime" if backend == "onnx" else "openvino")
    torch.manual_seed(0)
    eager = LamaPredictor(LamaConfig(**TINY_LAMA))
    other = LamaPredictor(LamaConfig(**TINY_LAMA), backend=backend)
    other.load_state_dict(eager.state_dict())
    cells = _cells(40)
    ref = eager.predict_many([cells, cells.T.copy()])
    out = other.predict_many([cells, cells.T.copy()])
    assert out.shape == ref.shape
    assert np.abs(out - ref).max() <= TOLERANCE
    # another batch size through the same converted graph
    assert np.abs(other.predict(cells) - ref[0]).max() <= TOLERANCE
    if backend == "onnx":  # the export was cached, with its checksum
        cached = sorted((tmp_path / "cache" / "onnx").glob("*.onnx"))
        assert len(cached) == 1 and cached[0].with_name(cached[0].name + ".tag").is_file()
        # a fresh predictor reuses it instead of exporting again
        monkeypatch.setattr(backends.ExportedModule, "_onnx_bytes",
                            lambda *a: pytest.fail("exported again despite the cache"))
        again = LamaPredictor(LamaConfig(**TINY_LAMA), backend=backend)
        again.load_state_dict(eager.state_dict())
        assert np.abs(again.predict(cells) - ref[0]).max() <= TOLERANCE


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["onnx", "openvino"])
def test_ldm_backend_samples_close_to_torch_eager(backend, tmp_path, monkeypatch, key_home):
    pytest.importorskip("onnxruntime" if backend == "onnx" else "openvino")
    eager = LatentDiffusionPredictor(LatentDiffusionConfig(**TINY_LDM), seed=0)
    other = LatentDiffusionPredictor(LatentDiffusionConfig(**TINY_LDM), backend=backend)
    other.load_state_dict(eager.state_dict())
    cells = _cells(16)
    ref = eager.predict(cells, n_samples=3, generator=5)
    out = other.predict(cells, n_samples=3, generator=5)
    assert np.abs(out - ref).max() <= TOLERANCE


@pytest.mark.slow
def test_a_swapped_graph_with_a_recomputed_digest_is_not_used(tmp_path, monkeypatch, key_home):
    """Another valid graph (a model with other weights) put in an entry's place, its
    ``.sha256`` and ``.tag`` recomputed from its bytes: exported again, never run."""
    import hashlib

    pytest.importorskip("onnxruntime")
    torch.manual_seed(0)
    eager = LamaPredictor(LamaConfig(**TINY_LAMA))
    torch.manual_seed(1)
    stranger = LamaPredictor(LamaConfig(**TINY_LAMA))
    cells = _cells(40)
    onnx = LamaPredictor(LamaConfig(**TINY_LAMA), backend="onnx")
    onnx.load_state_dict(eager.state_dict())
    onnx.predict(cells)
    entry = next((tmp_path / "cache" / "onnx").glob("*.onnx"))
    other = LamaPredictor(LamaConfig(**TINY_LAMA), backend="onnx")
    other.load_state_dict(stranger.state_dict())
    wrong = other.predict(cells)
    graphs = sorted((tmp_path / "cache" / "onnx").glob("*.onnx"))
    swapped = next(g for g in graphs if g != entry).read_bytes()
    entry.write_bytes(swapped)
    digest = hashlib.sha256(swapped).hexdigest()
    entry.with_name(entry.name + ".sha256").write_text(digest + "\n")
    entry.with_name(entry.name + ".tag").write_text(digest + "\n")
    exports = []
    real = backends.ExportedModule._onnx_bytes
    monkeypatch.setattr(backends.ExportedModule, "_onnx_bytes",
                        lambda self, *a: exports.append(1) or real(self, *a))
    again = LamaPredictor(LamaConfig(**TINY_LAMA), backend="onnx")
    again.load_state_dict(eager.state_dict())
    out = again.predict(cells)
    assert exports == [1]  # the swapped entry was refused and the graph exported afresh
    ref = eager.predict(cells)
    assert np.abs(out - ref).max() <= TOLERANCE
    assert np.abs(wrong - ref).max() > 10 * TOLERANCE  # the swap would have shown
