"""Reverse diffusion for the PyTorch twin, with the shared noise streams of noise.py, so that
its samples can be compared one to one with the C++ engine's."""
import numpy as np
import torch

from . import noise, schedule


def make_schedule(cfg, sampler="ddpm", steps=None):
    if sampler == "ddpm":
        return schedule.ddpm(cfg)
    if sampler == "ddim":
        return schedule.ddim(cfg, steps)
    raise ValueError(f"unknown sampler {sampler!r}")


@torch.inference_mode()
def sample(model, target, nbr_pos, nbr_len, num_samples, seed, sched, snapshots=None,
           noise_rotation=None, x0_estimates=None):
    """-> world positions (B, num_samples, T_f, 2). Sample i of scene b uses the noise stream
    (seed + b, i). `snapshots`, if a list, receives x after every iteration (R, T_f, 2).
    `noise_rotation` (2x2, or (B, 2, 2) per scene), if given, rotates every noise draw z -> z R:
    the equivariance tests' way to feed a rotated scene the rotated noise. `x0_estimates`, if a
    list, receives every iteration's estimate of the clean future as world positions (B,
    num_samples, T_f, 2): x0_hat = (x_k - sqrt(1 - abar_k) eps_hat) / sqrt(abar_k)."""
    cfg = model.cfg
    b = target.shape[0]
    ctx = model.encode(target, nbr_pos, nbr_len)
    rows = torch.arange(b).repeat_interleave(num_samples)
    sample_idx = np.tile(np.arange(num_samples), b)
    seeds = seed + rows.numpy()
    rctx = model.select(ctx, rows)
    dims = 2 * cfg.future_len

    def draw(iteration):
        z = np.stack([noise.normals(s, i, iteration, dims) for s, i in zip(seeds, sample_idx)])
        z = torch.from_numpy(z).reshape(-1, cfg.future_len, 2)
        if noise_rotation is None:
            return z
        # One 2x2 for every scene, or (B, 2, 2): one per scene (the rotated evaluation).
        return z @ (noise_rotation[rows] if noise_rotation.dim() == 3 else noise_rotation)

    abars = schedule.alpha_bars(cfg)
    x = draw(0)
    for it, k in enumerate(sched.timesteps):
        kk = torch.full((x.shape[0],), int(k), dtype=torch.long)
        eps = model.denoise(x, kk, rctx)
        if x0_estimates is not None:
            abar = float(abars[k])
            x0 = (x.double() - np.sqrt(1 - abar) * eps.double()) / np.sqrt(abar)
            x0_estimates.append(model.to_positions(x0.float(), target[rows, -1], rctx["last_offset"])
                                .reshape(b, num_samples, cfg.future_len, 2))
        x = float(sched.a[it]) * x + float(sched.b[it]) * eps
        if sched.sigma[it] > 0:
            x = x + float(sched.sigma[it]) * draw(it + 1)
        if snapshots is not None:
            snapshots.append(x.clone())
    pos = model.to_positions(x, target[rows, -1], rctx["last_offset"])
    return pos.reshape(b, num_samples, cfg.future_len, 2)
