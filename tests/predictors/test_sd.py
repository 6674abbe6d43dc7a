"""Tests for the ``sd`` family: the whole user path on CPU with a tiny random SD-inpainting
pipeline built from configs (as diffusers' own tests do) and a CLIP tokenizer written offline
from a tiny vocabulary: save the pipeline folder, fine-tune 2 steps with accelerate, resume,
load the fine-tuned checkpoint, predict with 2 steps.  The predictor interface (shapes, observed
cells restored, samples that differ, the save/load round trip) is the conformance check's, in
test_checker.py."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

pytest.importorskip("transformers")
pytest.importorskip("accelerate")

from tests.helpers.predictors import SD_RES as RES  # noqa: E402
from tests.helpers.predictors import TINY_FAMILIES  # noqa: E402


@pytest.fixture(scope="module")
def tiny_pipeline(tiny_sd_pipeline) -> Path:
    return tiny_sd_pipeline


def make(pipeline_dir, **kw):
    from genexplore.predictors.sd import StableDiffusionConfig, StableDiffusionPredictor

    cfg = dict(TINY_FAMILIES["sd"], pipeline_dir=str(pipeline_dir))
    cfg.update(kw)
    return StableDiffusionPredictor(StableDiffusionConfig(**cfg))


def observed_grid() -> OccupancyGrid:
    cells = np.full((20, 24), UNKNOWN, np.uint8)
    cells[:8] = FREE
    cells[2:5, 3:9] = OCCUPIED
    return OccupancyGrid(cells)


def test_classifier_free_guidance_path_runs(tiny_pipeline):
    out = make(tiny_pipeline, guidance_scale=3.0).predict(observed_grid(), generator=0)
    assert out.shape == (1, 20, 24) and np.isfinite(out).all()


def test_bad_pipeline_folder_is_refused(tmp_path):
    from genexplore.predictors.sd import StableDiffusionConfig, StableDiffusionPredictor

    with pytest.raises(ValueError, match="pipeline_dir is empty"):
        StableDiffusionPredictor(StableDiffusionConfig())
    with pytest.raises(FileNotFoundError, match="model_index.json"):
        StableDiffusionPredictor(StableDiffusionConfig(pipeline_dir=str(tmp_path)))
    (tmp_path / "model_index.json").write_text("{}")
    with pytest.raises(FileNotFoundError, match="lacks the part"):
        StableDiffusionPredictor(StableDiffusionConfig(pipeline_dir=str(tmp_path)))


def test_finetune_resume_load_and_predict(tiny_pipeline, tiny_store, tmp_path):
    from safetensors.torch import load_file

    from genexplore.predictors.base import MapPredictor
    from genexplore.predictors.sd import SDFinetuneConfig, StableDiffusionPredictor, finetune

    cfg = SDFinetuneConfig(resolution=RES, steps=1, batch_size=2, lr=1e-3, warmup_steps=0,
                           checkpoint_every=1, cpu=True)
    out = tmp_path / "run"
    finetune(tiny_pipeline, tiny_store, out, cfg)
    assert json.loads((out / "progress.json").read_text())["step"] == 1
    final = finetune(tiny_pipeline, tiny_store, out, replace(cfg, steps=2))
    assert json.loads((out / "progress.json").read_text())["step"] == 2
    assert (final / "MODEL_CARD.md").is_file()

    base = make(tiny_pipeline)
    tuned_weights = load_file(str(final / "model.safetensors"))
    base_weights = base.state_dict()
    assert set(tuned_weights) == set(base_weights)  # only the UNet is stored
    assert any(not np.allclose(tuned_weights[k].numpy(), base_weights[k].numpy())
               for k in base_weights)

    with pytest.raises(ValueError, match="option.s. lr differ"):
        finetune(tiny_pipeline, tiny_store, out, replace(cfg, lr=1.0))

    tuned = MapPredictor.from_pretrained(final)
    assert isinstance(tuned, StableDiffusionPredictor)
    tuned = StableDiffusionPredictor.from_pretrained(final)
    grid = observed_grid()
    fast = type(tuned)(replace(tuned.config, num_inference_steps=2, guidance_scale=1.0,
                               max_scale=4.0))
    fast.load_state_dict(tuned.state_dict())
    a = fast.predict(grid, n_samples=2, generator=3)
    assert a.shape == (2, 20, 24)
    assert not np.array_equal(a, base.predict(grid, n_samples=2, generator=3))


def test_importing_sd_does_not_import_transformers_or_accelerate():
    code = ("import sys, genexplore.predictors, genexplore.predictors.sd; "
            "print('transformers' in sys.modules or 'accelerate' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_damaged_progress_file_is_one_data_error(tiny_pipeline, tiny_store, tmp_path):
    from genexplore.core.errors import DataError
    from genexplore.predictors.sd import SDFinetuneConfig, finetune

    cfg = SDFinetuneConfig(resolution=RES, steps=1, batch_size=2, cpu=True)
    out = tmp_path / "run"
    out.mkdir()
    (out / "progress.json").write_text('{"step": 1, "conf')
    with pytest.raises(DataError, match=r"fine-tuning progress file .*progress.json is not "
                                        "valid JSON"):
        finetune(tiny_pipeline, tiny_store, out, cfg)
    (out / "progress.json").write_text('[1, 2]')
    with pytest.raises(DataError, match="no 'config' mapping"):
        finetune(tiny_pipeline, tiny_store, out, cfg)
