"""Fixtures of the predictor tests: tiny stores and tiny models (built by :mod:`tests.helpers.predictors`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.helpers.predictors import TINY_FAMILIES, TINY_LAMA, build_tiny_pipeline, write_tiny_store


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory) -> Path:
    """Path of a tiny store with a ``train`` (6 maps x 2 x 3) and a ``test`` (3 x 2 x 5) split."""
    return write_tiny_store(tmp_path_factory.mktemp("store") / "tiny.zarr")


@pytest.fixture()
def tiny_lama():
    import torch

    from genexplore.predictors.lama import LamaConfig, LamaPredictor

    torch.manual_seed(0)
    return LamaPredictor(LamaConfig(**TINY_LAMA))


@pytest.fixture(scope="session")
def tiny_sd_pipeline(tmp_path_factory) -> Path:
    pytest.importorskip("transformers")
    pytest.importorskip("accelerate")
    return build_tiny_pipeline(tmp_path_factory.mktemp("sd") / "pipeline")


@pytest.fixture()
def make_tiny(request):
    """``make_tiny(name)``: a fresh tiny predictor of family ``name`` (seeded weights)."""
    from genexplore.predictors import make_predictor

    def make(name: str):
        import torch

        cfg = dict(TINY_FAMILIES[name])
        if name == "sd":
            cfg["pipeline_dir"] = str(request.getfixturevalue("tiny_sd_pipeline"))
        torch.manual_seed(0)
        return make_predictor(name, **cfg)

    return make
