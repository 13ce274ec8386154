"""The learning rate at each step: constant (the default), or a cosine decay to "lr_final".

The protocol's runs trained at a constant rate and their validation plateaued (docs/training.md, run 18).
Annealing the rate at the end of training is the usual way to settle into the basin a constant rate only
circles; the EMA already averages over about 1/(1 - ema) steps, so the gain is not guaranteed and is measured.
The rate depends on the step alone, so a resumed run continues the same schedule with nothing more in its
checkpoint; torch's CosineAnnealingLR computes the same curve but keeps a counter that would have to be saved
and restored beside the optimiser.
"""
import math


def learning_rate(step, total, lr, lr_final=None):
    """The rate for optimiser step `step` (0-based) of `total`: `lr` when lr_final is None, else a half
    cosine from `lr` at step 0 to `lr_final` at step total - 1."""
    if lr_final is None or total <= 1:
        return lr
    progress = min(max(step / (total - 1), 0.0), 1.0)
    return lr_final + 0.5 * (lr - lr_final) * (1.0 + math.cos(math.pi * progress))


def set_learning_rate(opt, rate):
    for group in opt.param_groups:
        group["lr"] = rate
