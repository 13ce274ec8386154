"""Diffusion schedules (docs/model.md#diffusion). Every sampler iteration is written as
x <- A x + B eps_hat + sigma z, so DDPM and DDIM share one update rule in both implementations.
Coefficients are computed in float64 and applied in float32, as the C++ engine does."""
import dataclasses

import numpy as np


def betas(cfg):
    return np.linspace(cfg.beta_start, cfg.beta_end, cfg.diffusion_steps, dtype=np.float64)


def alpha_bars(cfg):
    return np.cumprod(1.0 - betas(cfg))


@dataclasses.dataclass
class Schedule:
    timesteps: np.ndarray  # int, the k given to the denoiser at each iteration, descending
    a: np.ndarray
    b: np.ndarray
    sigma: np.ndarray


def ddpm(cfg):
    beta = betas(cfg)
    alpha = 1.0 - beta
    abar = np.cumprod(alpha)
    ks = np.arange(cfg.diffusion_steps - 1, -1, -1)
    a = 1.0 / np.sqrt(alpha[ks])
    b = -beta[ks] / (np.sqrt(1.0 - abar[ks]) * np.sqrt(alpha[ks]))
    sigma = np.sqrt(beta[ks])
    sigma[ks == 0] = 0.0  # z = 0 on the last step
    return Schedule(ks, a, b, sigma)


def ddim_timesteps(cfg, steps):
    """S timesteps evenly spread over [0, K-1], both ends included, descending."""
    if not 2 <= steps <= cfg.diffusion_steps:
        raise ValueError(f"DDIM steps must be in [2, {cfg.diffusion_steps}], got {steps}")
    k = cfg.diffusion_steps - 1
    return np.array([(k * i + (steps - 1) // 2) // (steps - 1)
                     for i in range(steps - 1, -1, -1)], dtype=np.int64)


def ddim(cfg, steps):
    abar = alpha_bars(cfg)
    ts = ddim_timesteps(cfg, steps)
    cur = abar[ts]
    prev = np.append(abar[ts[1:]], 1.0)
    a = np.sqrt(prev) / np.sqrt(cur)
    b = np.sqrt(1.0 - prev) - np.sqrt(prev) * np.sqrt(1.0 - cur) / np.sqrt(cur)
    return Schedule(ts, a, b, np.zeros(len(ts)))
