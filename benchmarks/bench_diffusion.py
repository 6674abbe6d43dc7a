"""Speed of the diffusion predictor families at their default (shipped-size) configs.

Random weights (speed does not depend on training).  On 2 torch threads (``THREADS``), float32:

* ms per UNet forward: RePaint's pixel UNet at 64 x 64 (batch 1 and batch 4), ldm's latent UNet
  at 16 x 16 (batch 4, the K = 4 sampling batch), ldm's VAE encode (1) / decode (4);
* ``ldm`` K = 4 samples of one 200 x 200 map through ``predict`` (target <= 0.4 s), with torch
  and (with the ``fast`` extra) ``backend="openvino"``;
* ``repaint`` K = 1 and K = 4 samples of one 200 x 200 map as configured (100 steps, jumps 10/10 = 910 UNet
  evaluations; the paper: about 30 s on an A100);
* training steps per hour at batch 16 (AdamW step included): repaint, ldm stage vae, ldm stage
  unet (an earlier measurement of a diffusers UNet at 64 x 64, batch 16, on this 2-core CPU:
  2,000-5,500 steps per hour, bf16 the faster).

Run: ``python benchmarks/run.py diffusion``.  The machine is shared; the figures are the
median of a few repeats.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

#: torch threads (the target is stated for 2; GENEXPLORE_BENCH_THREADS overrides, e.g. 1 on a
#: machine whose second core is busy).
THREADS = int(os.environ.get("GENEXPLORE_BENCH_THREADS", "2"))
#: The speed target for ldm, K = 4 samples of one map (seconds).
LDM_TARGET_S = 0.4


def _median_ms(fn, repeats: int = 5) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def _town_observation(seed: int = 0) -> np.ndarray:
    """A 200 x 200 partial map: free street band and boxes, half the map unknown."""
    from genexplore.world.grid import FREE, OCCUPIED, UNKNOWN

    rng = np.random.default_rng(seed)
    cells = np.full((200, 200), FREE, np.uint8)
    for _ in range(12):
        r, c = rng.integers(0, 180, size=2)
        cells[r: r + 20, c: c + 15] = OCCUPIED
    cells[:, 100:] = UNKNOWN
    return cells


def _train_steps_per_hour(predictor, stage: str | None, batch_size: int = 16, steps: int = 3):
    import torch

    s = predictor.resolution
    g = torch.Generator().manual_seed(0)
    target = (torch.rand(batch_size, 1, s, s, generator=g) > 0.8).float()
    mask = (torch.rand(batch_size, 1, s, s, generator=g) > 0.5).float()
    batch = {"target": target, "mask": mask,
             "image": torch.where(mask > 0, torch.full_like(target, 0.5), 1 - target)}
    if stage is not None:
        predictor.set_training_stage(stage)
    opt = torch.optim.AdamW(predictor.trainable_parameters(), lr=1e-4)
    predictor.model.train()

    def step():
        opt.zero_grad(set_to_none=True)
        predictor.training_loss(batch, generator=g).backward()
        opt.step()

    ms = _median_ms(step, repeats=steps)
    predictor.model.eval()
    return 3600.0 * 1000.0 / ms


def run() -> list[dict]:
    import torch

    from genexplore.predictors.ldm import LatentDiffusionConfig, LatentDiffusionPredictor
    from genexplore.predictors.repaint import RePaintConfig, RePaintPredictor

    torch.set_num_threads(THREADS)
    rows: list[dict] = []
    rp = RePaintPredictor(RePaintConfig(), seed=0)
    ldm = LatentDiffusionPredictor(LatentDiffusionConfig(), seed=0)
    rc, lc = rp.config, ldm.config
    with torch.inference_mode():
        for b in (1, 4):
            x = torch.randn(b, 1, rc.resolution, rc.resolution)
            rows.append(dict(name=f"repaint UNet forward, {rc.resolution}px batch {b}",
                             value=_median_ms(lambda: rp.model(x, 500)), unit="ms",
                             note=f"{rp.n_parameters() / 1e6:.2f} M params"))
        z = torch.randn(4, 2 * lc.latent_channels + 1, lc.latent_size, lc.latent_size)
        unet = ldm.model["unet"]
        rows.append(dict(name=f"ldm latent UNet forward, {lc.latent_size}px batch 4",
                         value=_median_ms(lambda: unet(z, 500)), unit="ms",
                         note=f"{sum(p.numel() for p in unet.parameters()) / 1e6:.2f} M params"))
        vae = ldm.model["vae"]
        img = torch.randn(1, 1, lc.resolution, lc.resolution)
        lat = torch.randn(4, lc.latent_channels, lc.latent_size, lc.latent_size)
        rows.append(dict(name="ldm VAE encode, batch 1", value=_median_ms(lambda: vae.encode(img)),
                         unit="ms",
                         note=f"{sum(p.numel() for p in vae.parameters()) / 1e6:.2f} M params"))
        rows.append(dict(name="ldm VAE decode, batch 4", value=_median_ms(lambda: vae.decode(lat)),
                         unit="ms"))

    cells = _town_observation()
    ms = _median_ms(lambda: ldm.predict(cells, n_samples=4, generator=0), repeats=3)
    target = dict(target=f"<= {LDM_TARGET_S:g}", target_op="<=", target_value=LDM_TARGET_S)
    rows.append(dict(name=f"ldm K=4 per 200x200 map ({lc.sampler}, {lc.num_inference_steps} steps)",
                     value=ms / 1000.0, unit="s", **target,
                     note=f"{THREADS} threads, encode/decode included, random weights, torch"))
    from genexplore.predictors.backends import require_backend

    try:
        require_backend("openvino")
    except ValueError:
        pass  # the fast extra is not installed
    else:
        fast = LatentDiffusionPredictor(LatentDiffusionConfig(), backend="openvino")
        fast.load_state_dict(ldm.state_dict())
        ms = _median_ms(lambda: fast.predict(cells, n_samples=4, generator=0), repeats=3)
        rows.append(dict(name="ldm K=4 per 200x200 map, backend openvino", value=ms / 1000.0,
                         unit="s", **target,
                         note=f"{THREADS} threads; UNet and VAE decoder in OpenVINO"))
    for k in (1, 4):  # K chains run as one batch
        t0 = time.perf_counter()
        rp.predict(cells, n_samples=k, generator=0)
        rows.append(dict(name=f"repaint K={k} per 200x200 map ({rp.n_unet_evaluations()} UNet evals)",
                         value=time.perf_counter() - t0, unit="s",
                         note=f"{rc.num_inference_steps} steps, jumps {rc.jump_length}/"
                              f"{rc.jump_n_sample}; paper: ~30 s on an A100"))

    rows.append(dict(name="repaint training, batch 16", value=_train_steps_per_hour(rp, None),
                     unit="steps/h", note="fp32; earlier on this CPU: 2,000-5,500 at 64x64"))
    for stage in ("vae", "unet"):
        rows.append(dict(name=f"ldm training stage {stage}, batch 16",
                         value=_train_steps_per_hour(ldm, stage), unit="steps/h", note="fp32"))
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
