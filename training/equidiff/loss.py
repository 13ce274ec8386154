"""The noise-prediction loss, optionally split along and across the target's heading.

I-80's lateral positions are lane centres, not measurements (docs/data.md): a model trained on them learns
that vehicles never drift across the road and that a lane change is a jump, and gives those jumps almost no
density (docs/evaluation.md, "Calibration along and across the heading, measured"). `cross_weight` < 1
scales the cross-track part of the squared error for a batch from such a file, so its lateral motion is
learned from files that measure it. The noise is drawn in world coordinates; projecting the error on the
heading and its normal is a rotation, so cross_weight = 1 is the plain mean squared error.

`step_weights` (one per future step, mean 1) reallocates the loss between horizons: a deterministic ridge
regression on the target's own history beats the model at 1-3 s (docs/results/predictability.md), so the
first steps can be given more of the network's capacity. Each step's noise still has the same optimum (the
conditional mean); only where the fit spends its errors changes.
"""
import torch

STILL_METRES = 0.05   # below this a displacement gives no heading (as the engine's noise frame)


def heading(target):
    """Unit heading per scene from the history (b, T, 2), as the engine's noise frame: the last 1 s
    displacement, else the last step, each only if at least STILL_METRES long. Returns (u, moving): u is
    (1, 0) where the target stands still, and moving is False there."""
    long = target[:, -1] - target[:, -6]
    short = target[:, -1] - target[:, -2]
    use_long = long.norm(dim=-1, keepdim=True) >= STILL_METRES
    d = torch.where(use_long, long, short)
    n = d.norm(dim=-1, keepdim=True)
    moving = n[:, 0] >= STILL_METRES
    u = torch.where(moving[:, None], d / n.clamp_min(1e-12), torch.tensor([1.0, 0.0], dtype=d.dtype))
    return u, moving


def early_step_weights(future_len, first, weight):
    """Weights per future step: `weight` for the first `first` steps, 1 after, scaled to mean 1."""
    w = torch.ones(future_len, dtype=torch.float64)
    w[:first] = weight
    return w / w.mean()


def noise_loss(eps, eps_hat, target, cross_weight=1.0, step_weights=None):
    """Mean squared error of the predicted noise (b, F, 2); the cross-track part scaled by cross_weight
    where the target moves (a standing target has no heading: its error counts in full), each future
    step's error by step_weights (F,) when given."""
    err = eps - eps_hat
    if cross_weight == 1.0 and step_weights is None:
        return err.pow(2).mean()
    if cross_weight == 1.0:
        per_step = err.pow(2).sum(-1)
    else:
        u, moving = heading(target.to(err.dtype))
        along = (err * u[:, None, :]).sum(-1)
        cross = err[..., 1] * u[:, None, 0] - err[..., 0] * u[:, None, 1]
        w = torch.where(moving, torch.tensor(float(cross_weight), dtype=err.dtype),
                        torch.tensor(1.0, dtype=err.dtype))
        per_step = along.pow(2) + w[:, None] * cross.pow(2)
    if step_weights is not None:
        per_step = per_step * step_weights.to(per_step)[None, :]
    return per_step.mean() / 2
