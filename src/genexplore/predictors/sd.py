"""Stable Diffusion inpainting, fine-tuned on occupancy maps: the paper's chosen predictor.

The paper fine-tunes the Stable Diffusion v1.2 inpainting model with the fixed prompt "an
occupancy grid" (250,000 steps on a GPU) and samples it with 50 steps.  Nothing is downloaded
here: the user supplies a diffusers ``StableDiffusionInpaintPipeline`` folder on local disk
(``model_index.json`` with ``unet/``, ``vae/``, ``text_encoder/``, ``tokenizer/`` and
``scheduler/``; loaded with ``local_files_only=True``).

* :func:`finetune` ``(pipeline_dir, data_path, out_dir, SDFinetuneConfig(...))`` trains the
  UNet (VAE and text encoder frozen, as diffusers' fine-tuning scripts do) on a genexplore
  snapshot store with an ``accelerate`` loop: SD-inpainting's objective on the latents of the
  true map, conditioned on the in-domain observation mask and the latent of the observed image
  (the paper found in-domain masks essential).  It checkpoints with ``Accelerator.save_state``
  every ``checkpoint_every`` steps and resumes from there when run again; the result,
  ``out_dir/final``, is a genexplore checkpoint: ``config.json`` (naming ``pipeline_dir``) and
  ``model.safetensors`` (the fine-tuned UNet only, so the frozen parts are not copied).
* :class:`StableDiffusionPredictor` loads the pipeline from ``config.pipeline_dir`` (and, through
  ``MapPredictor.from_pretrained``, the fine-tuned UNet) and inpaints with the diffusers
  pipeline, 50 steps by default.

Image convention: the encoded map (occupied 0, free 1, unknown 0.5) is replicated to three
RGB channels (black occupied, white free, gray unknown, as in the paper), the mask is
genexplore's (1 = unknown), which is also SD-inpainting's (1 = repaint); the generated RGB image
maps back to occupancy probability ``1 - mean(R, G, B)``.

This family is an optional install (``pip install genexplore[sd]``: transformers and
accelerate); they are imported only inside this module's functions.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.config import (
    check_bool,
    check_choice,
    check_instance,
    check_int,
    check_positive,
    check_range,
)
from genexplore.core.errors import DataError, InputError
from genexplore.predictors.common import check_resolution
from genexplore.predictors.data import DataConfig
from genexplore.predictors.torch_base import TorchPredictor, torch_generator

PROMPT = "an occupancy grid"
DTYPES = ("float32", "float16", "bfloat16")
MIXED_PRECISION = ("no", "fp16", "bf16")
PIPELINE_PARTS = ("unet", "vae", "text_encoder", "tokenizer", "scheduler")


def check_pipeline_dir(pipeline_dir: str | Path) -> Path:
    """The folder of a diffusers SD-inpainting pipeline, or a clear error naming what is missing."""
    path = Path(pipeline_dir).expanduser()
    if not str(pipeline_dir):
        raise InputError(
            "pipeline_dir is empty: the sd predictor needs a local diffusers "
            "StableDiffusionInpaintPipeline folder (nothing is downloaded)"
        )
    if not (path / "model_index.json").is_file():
        raise FileNotFoundError(
            f"{path} is not a diffusers pipeline folder (no model_index.json); pass a local "
            "StableDiffusionInpaintPipeline folder"
        )
    missing = [p for p in PIPELINE_PARTS if not (path / p).is_dir()]
    if missing:
        raise FileNotFoundError(f"pipeline folder {path} lacks the part(s) {', '.join(missing)}")
    return path.resolve()


def _torch_dtype(name: str):
    import torch

    return {"float32": torch.float32, "float16": torch.float16, "bfloat16": torch.bfloat16}[name]


@dataclass(frozen=True)
class StableDiffusionConfig:
    """``pipeline_dir``: the local diffusers inpainting pipeline (its VAE, text encoder,
    tokenizer and scheduler are used as they are; its UNet is replaced by a fine-tuned
    checkpoint's); ``resolution``: square image side in pixels (the paper: 512, a multiple of
    8 that the VAE divides); ``max_scale``: largest accepted map side as a multiple of
    ``resolution``; ``prompt``: the fixed text prompt; ``num_inference_steps``: denoising
    steps (paper: 50); ``guidance_scale``: classifier-free guidance (1 = off, half the cost;
    diffusers' default 7.5); ``dtype``: weights' dtype at inference."""

    pipeline_dir: str = ""
    resolution: int = 512
    max_scale: float = 2.0
    prompt: str = PROMPT
    num_inference_steps: int = 50
    guidance_scale: float = 7.5
    dtype: str = "float32"

    def __post_init__(self) -> None:
        if not isinstance(self.pipeline_dir, str):
            object.__setattr__(self, "pipeline_dir", str(self.pipeline_dir))
        check_resolution(self.resolution, self.max_scale)
        if not isinstance(self.prompt, str):
            raise InputError(f"prompt must be a string, got {self.prompt!r}")
        check_int("num_inference_steps", self.num_inference_steps, 1, 1000)
        check_range("guidance_scale", self.guidance_scale, 0.0, 50.0)
        check_choice("dtype", self.dtype, DTYPES)


@dataclass(frozen=True)
class SDFinetuneConfig:
    """Options of :func:`finetune`.  ``resolution``: training image side (paper 512);
    ``steps``: optimizer steps (paper 250,000); ``batch_size`` per step (before
    ``gradient_accumulation_steps``); ``lr``: AdamW learning rate (constant after
    ``warmup_steps``); ``mixed_precision``: accelerate's ``"no"``, ``"fp16"`` or ``"bf16"``;
    ``checkpoint_every``: steps between ``save_state`` checkpoints; ``seed``: data order and
    noise; ``cpu``: force the CPU (tests); ``data``: which snapshots (in-domain masks)."""

    resolution: int = 512
    steps: int = 250_000
    batch_size: int = 4
    gradient_accumulation_steps: int = 1
    lr: float = 1e-5
    warmup_steps: int = 500
    grad_clip: float = 1.0
    mixed_precision: str = "no"
    checkpoint_every: int = 1000
    seed: int = 0
    prompt: str = PROMPT
    cpu: bool = False
    data: DataConfig = field(default_factory=DataConfig)

    def __post_init__(self) -> None:
        check_resolution(self.resolution, 8.0)
        for name in ("steps", "batch_size", "gradient_accumulation_steps", "checkpoint_every"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), 1))
        check_positive("lr", self.lr)
        object.__setattr__(self, "warmup_steps", check_int("warmup_steps", self.warmup_steps, 0))
        check_positive("grad_clip", self.grad_clip, allow_zero=True)
        check_choice("mixed_precision", self.mixed_precision, MIXED_PRECISION)
        object.__setattr__(self, "seed", check_int("seed", self.seed, 0, 2**63 - 1))
        check_bool("cpu", self.cpu)
        check_instance("data", self.data, DataConfig)


class StableDiffusionPredictor(TorchPredictor):
    """A (fine-tuned) SD-inpainting pipeline; ``self.model`` is its UNet, the trained part."""

    name = "sd"
    config_class = StableDiffusionConfig
    stochastic = True

    def build_model(self):
        from diffusers import AutoencoderKL, StableDiffusionInpaintPipeline, UNet2DConditionModel
        from transformers import CLIPTextModel, CLIPTokenizer

        path = check_pipeline_dir(self.config.pipeline_dir)
        dtype = _torch_dtype(self.config.dtype)
        common = dict(local_files_only=True, torch_dtype=dtype)
        unet = UNet2DConditionModel.from_pretrained(path, subfolder="unet", **common)
        if unet.config.in_channels != 9:
            raise InputError(
                f"{path}/unet has {unet.config.in_channels} input channels; an inpainting "
                "pipeline's UNet has 9 (latent 4 + mask 1 + masked-image latent 4)"
            )
        vae = AutoencoderKL.from_pretrained(path, subfolder="vae", **common)
        text_encoder = CLIPTextModel.from_pretrained(path, subfolder="text_encoder", **common)
        tokenizer = CLIPTokenizer.from_pretrained(path, subfolder="tokenizer", local_files_only=True)
        scheduler = _load_scheduler(path)
        for module in (vae, text_encoder):
            module.requires_grad_(False)
            module.to(self.device).eval()
        self.pipeline = StableDiffusionInpaintPipeline(
            vae=vae, text_encoder=text_encoder, tokenizer=tokenizer, unet=unet,
            scheduler=scheduler, safety_checker=None, feature_extractor=None,
            requires_safety_checker=False,
        )
        self.pipeline.set_progress_bar_config(disable=True)
        return unet

    def _inpaint(
        self, images: np.ndarray, masks: np.ndarray, n_samples: int, generator: Any
    ) -> np.ndarray:
        import torch

        g = torch_generator(generator)
        s = images.shape[-1]
        maps = []
        # One pipeline call per map (its K samples batched): the pipeline tiles the mask and
        # image latents map-major but repeats prompts sample-major, so a multi-map call would
        # only be correct because every prompt is the same; one map per call keeps it plain.
        for image, mask in zip(images, masks):
            rgb = torch.from_numpy(np.repeat(image[None, None], 3, axis=1).astype(np.float32))
            with torch.inference_mode():
                out = self.pipeline(
                    prompt=self.config.prompt,
                    image=rgb,
                    mask_image=torch.from_numpy(mask[None, None].astype(np.float32)),
                    height=s,
                    width=s,
                    num_inference_steps=self.config.num_inference_steps,
                    guidance_scale=self.config.guidance_scale,
                    num_images_per_prompt=n_samples,
                    generator=g,
                    output_type="np",
                ).images
            maps.append(1.0 - np.asarray(out, dtype=np.float32).mean(axis=-1))
        return np.clip(np.stack(maps), 0.0, 1.0)


def _load_scheduler(path: Path):
    """The pipeline's own noise scheduler class, read from its ``scheduler/`` config."""
    import diffusers

    from genexplore.core.fileio import read_json_file

    cfg = read_json_file(path / "scheduler" / "scheduler_config.json", "scheduler config",
                         error=DataError)
    if not isinstance(cfg, dict):
        raise DataError(f"{path}/scheduler/scheduler_config.json must hold a JSON object")
    cls = getattr(diffusers, cfg.get("_class_name", "PNDMScheduler"), None)
    if cls is None:
        raise InputError(f"{path}/scheduler names an unknown scheduler {cfg.get('_class_name')!r}")
    return cls.from_pretrained(path, subfolder="scheduler", local_files_only=True)


# -- fine-tuning -------------------------------------------------------------------------------
STATE_DIR = "accelerate_state"
PROGRESS_NAME = "progress.json"


def finetune(
    pipeline_dir: str | Path,
    data_path: str | Path,
    out_dir: str | Path,
    config: SDFinetuneConfig | None = None,
) -> Path:
    """Fine-tune the UNet of ``pipeline_dir`` on the store ``data_path``; returns ``out_dir/final``.

    Resumable: ``out_dir/accelerate_state`` (``Accelerator.save_state``: UNet, optimizer, RNG
    states) and ``out_dir/progress.json`` (step, data position, noise generator state) are
    written every ``config.checkpoint_every`` steps; running again with the same ``out_dir``
    continues from there (``steps`` may be raised; the other options must match).
    """
    import torch
    import torch.nn.functional as F
    from accelerate import Accelerator
    from diffusers import DDPMScheduler
    from tqdm.auto import tqdm

    from genexplore.core.config import to_dict
    from genexplore.core.fileio import atomic_write_text, read_json_file
    from genexplore.datagen.store import SnapshotStore
    from genexplore.predictors.data import SnapshotBatches

    config = config or SDFinetuneConfig()
    path = check_pipeline_dir(pipeline_dir)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    progress_path = out_dir / PROGRESS_NAME
    progress = (read_json_file(progress_path, "fine-tuning progress file", error=DataError)
                if progress_path.is_file() else None)
    if progress is not None and not (isinstance(progress, dict)
                                     and isinstance(progress.get("config"), dict)):
        raise DataError(f"fine-tuning progress file {progress_path} has no 'config' mapping; "
                        "is it from genexplore?")
    wanted = {**to_dict(config), "pipeline_dir": str(path)}
    if progress is not None:
        stored = progress["config"]
        diff = sorted(k for k in set(stored) | set(wanted)
                      if k not in ("steps", "checkpoint_every") and stored.get(k) != wanted.get(k))
        if diff:
            raise InputError(
                f"cannot resume {out_dir}: option(s) {', '.join(diff)} differ from the "
                "checkpoint's; use the same options (only steps and checkpoint_every may change) "
                "or choose another out_dir"
            )

    accelerator = Accelerator(
        mixed_precision=config.mixed_precision, cpu=config.cpu,
        gradient_accumulation_steps=config.gradient_accumulation_steps,
        project_dir=str(out_dir),
    )
    predictor = StableDiffusionPredictor(
        StableDiffusionConfig(pipeline_dir=str(path), resolution=config.resolution,
                              prompt=config.prompt),
        device=str(accelerator.device),
    )
    pipe = predictor.pipeline
    unet = predictor.model
    unet.requires_grad_(True)
    noise_scheduler = DDPMScheduler.from_config(pipe.scheduler.config)
    optimizer = torch.optim.AdamW(unet.parameters(), lr=config.lr)
    lr_sched = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda i: min(1.0, (i + 1) / max(1, config.warmup_steps))
    )
    unet, optimizer, lr_sched = accelerator.prepare(unet, optimizer, lr_sched)

    store = SnapshotStore.open(data_path)
    data = SnapshotBatches(store, resolution=config.resolution, batch_size=config.batch_size,
                           seed=config.seed, config=config.data)
    gen = torch.Generator(device="cpu")
    gen.manual_seed(int(np.random.SeedSequence([config.seed, 11]).generate_state(1)[0]))
    step = 0
    if progress is not None:
        accelerator.load_state(str(out_dir / STATE_DIR))
        data.load_state_dict(progress["data"])
        gen.set_state(torch.tensor(progress["generator"], dtype=torch.uint8))
        step = int(progress["step"])

    def save() -> None:
        accelerator.save_state(str(out_dir / STATE_DIR))
        atomic_write_text(progress_path, json.dumps({
            "config": wanted, "step": step, "data": data.state_dict(),
            "generator": gen.get_state().tolist()}) + "\n")

    device = accelerator.device
    vae, text_encoder = pipe.vae, pipe.text_encoder
    sf = float(vae.config.scaling_factor)
    with torch.no_grad():
        ids = pipe.tokenizer(
            config.prompt, padding="max_length", max_length=pipe.tokenizer.model_max_length,
            truncation=True, return_tensors="pt",
        ).input_ids.to(device)
        prompt_states = text_encoder(ids)[0]
    weight_dtype = vae.dtype
    unet.train()
    with tqdm(total=config.steps, initial=step, unit="step", desc="finetune sd",
              disable=not accelerator.is_local_main_process) as bar:
        while step < config.steps:
            batch = data.next_batch()
            with accelerator.accumulate(unet):
                truth = (2.0 * batch["truth_image"] - 1.0).repeat(1, 3, 1, 1)
                masked = (2.0 * batch["image"] - 1.0).repeat(1, 3, 1, 1)
                mask = batch["mask"]
                with torch.no_grad():
                    z0 = vae.encode(truth.to(device, weight_dtype)).latent_dist.sample(gen) * sf
                    zm = vae.encode(masked.to(device, weight_dtype)).latent_dist.sample(gen) * sf
                    m = F.interpolate(mask.to(device, weight_dtype), size=z0.shape[-2:])
                noise = torch.randn(z0.shape, generator=gen).to(device, z0.dtype)
                t = torch.randint(0, noise_scheduler.config.num_train_timesteps, (z0.shape[0],),
                                  generator=gen).to(device)
                noisy = noise_scheduler.add_noise(z0, noise, t)
                if noise_scheduler.config.prediction_type == "v_prediction":
                    goal = noise_scheduler.get_velocity(z0, noise, t)
                else:
                    goal = noise
                states = prompt_states.expand(z0.shape[0], -1, -1)
                pred = unet(torch.cat([noisy, m, zm], dim=1), t, states).sample
                loss = F.mse_loss(pred.float(), goal.float())
                accelerator.backward(loss)
                if accelerator.sync_gradients and config.grad_clip > 0:
                    accelerator.clip_grad_norm_(unet.parameters(), config.grad_clip)
                optimizer.step()
                lr_sched.step()
                optimizer.zero_grad(set_to_none=True)
            if accelerator.sync_gradients:
                step += 1
                bar.update(1)
                bar.set_postfix(loss=f"{float(loss.detach()):.4f}")
                if step % config.checkpoint_every == 0 or step == config.steps:
                    save()

    accelerator.wait_for_everyone()
    predictor.model = accelerator.unwrap_model(unet).eval()
    final = out_dir / "final"
    predictor.save_pretrained(final, training={
        "pipeline_dir": str(path), "data": str(data_path), "steps": step,
        "finetune_config": to_dict(config),
    })
    atomic_write_text(final / "MODEL_CARD.md", (
        "# sd (fine-tuned Stable Diffusion inpainting)\n\n"
        f"- base pipeline: `{path}` (VAE, text encoder, tokenizer, scheduler used as they are)\n"
        f"- fine-tuned UNet: `model.safetensors`, {step} steps at batch "
        f"{config.batch_size} x {config.gradient_accumulation_steps}, lr {config.lr}, "
        f"{config.resolution} px, prompt {config.prompt!r}\n"
        f"- data: `{data_path}` (in-domain observation masks)\n"
    ))
    return final
