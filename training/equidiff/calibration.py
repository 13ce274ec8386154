"""The spread calibration of model/src/calibration.cc (docs/calibration.md), for the PyTorch twin's
evaluator: the samples' deviations from their mean at each step, split along and across the
target's heading (its last 1 s displacement if at least 0.5 m, else its last displacement, else
the x axis), scaled by the weights' per-horizon factors (linear between the knots, held outside)."""
import json

import torch


def from_metadata(meta):
    """The weights' 'calibration' metadata as a dict, or None."""
    text = meta.get("calibration")
    return json.loads(text) if text else None


def heading(history):
    """history (B, T, 2) -> unit heading (B, 2), double."""
    h = history.double()
    d1 = h[:, -1] - h[:, -6] if h.shape[1] >= 6 else torch.zeros_like(h[:, -1])
    d0 = h[:, -1] - h[:, -2]
    n1, n0 = d1.norm(dim=-1, keepdim=True), d0.norm(dim=-1, keepdim=True)
    x_axis = torch.tensor([1.0, 0.0], dtype=torch.float64).expand_as(d0)
    u0 = torch.where(n0 >= 1e-9, d0 / n0.clamp_min(1e-300), x_axis)
    return torch.where(n1 >= 0.5, d1 / n1.clamp_min(1e-300), u0)


def scales_at(cal, t):
    hs, a, c = cal["horizons_s"], cal["along"], cal["across"]
    if t <= hs[0]:
        return a[0], c[0]
    if t >= hs[-1]:
        return a[-1], c[-1]
    k = next(i for i in range(1, len(hs)) if hs[i] >= t)
    w = (t - hs[k - 1]) / (hs[k] - hs[k - 1])
    return a[k - 1] + w * (a[k] - a[k - 1]), c[k - 1] + w * (c[k] - c[k - 1])


def apply(cal, history, samples, dt):
    """samples (B, S, T_f, 2) double, history (B, T, 2) -> calibrated samples (a new tensor)."""
    if not cal or not cal["horizons_s"]:
        return samples
    u = heading(history)[:, None, :]                   # (B, 1, 2)
    v = torch.stack([-u[..., 1], u[..., 0]], -1)
    out = samples.clone()
    for t in range(samples.shape[2]):
        a, c = scales_at(cal, dt * (t + 1))
        if a == 1.0 and c == 1.0:
            continue
        m = samples[:, :, t].mean(1, keepdim=True)     # (B, 1, 2)
        d = samples[:, :, t] - m
        da = a * (d * u).sum(-1, keepdim=True)
        dc = c * (d * v).sum(-1, keepdim=True)
        out[:, :, t] = m + da * u + dc * v
    return out
