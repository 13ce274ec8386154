"""The noise loss split along and across the heading (equidiff/loss.py): weight 1 is the plain mean squared
error, weight 0 ignores exactly the cross-track error of moving targets, and the split turns with the scene."""
import math

import torch

from equidiff.loss import heading, noise_loss


def history(b, angle, speed=2.0, still=()):
    """b straight histories of 15 points heading at `angle` (rows in `still` stand still)."""
    t = torch.arange(15, dtype=torch.float64)
    d = torch.tensor([math.cos(angle), math.sin(angle)], dtype=torch.float64)
    h = (speed * t[:, None] * d).expand(b, 15, 2).clone()
    for i in still:
        h[i] = 5.0
    return h


def test_weight_one_is_the_mean_squared_error():
    g = torch.Generator().manual_seed(0)
    eps, eps_hat = torch.randn(6, 25, 2, generator=g), torch.randn(6, 25, 2, generator=g)
    target = history(6, 0.7)
    assert torch.equal(noise_loss(eps, eps_hat, target, 1.0), (eps - eps_hat).pow(2).mean())
    # Any weight splits the same error: the projection is a rotation.
    half = noise_loss(eps, eps_hat, target, 0.5)
    full = (eps - eps_hat).pow(2).mean()
    assert 0.5 * full < half < full


def test_weight_zero_ignores_only_the_cross_track_error_of_moving_targets():
    angle = 0.7
    target = history(4, angle, still=(3,))
    left = torch.tensor([-math.sin(angle), math.cos(angle)], dtype=torch.float64)
    along = torch.tensor([math.cos(angle), math.sin(angle)], dtype=torch.float64)
    eps = torch.zeros(4, 25, 2, dtype=torch.float64)
    cross_error = eps + 0.3 * left
    assert noise_loss(eps[:3], cross_error[:3], target[:3], 0.0).item() < 1e-30
    along_error = eps + 0.3 * along
    assert math.isclose(noise_loss(eps, along_error, target, 0.0).item(), 0.09 / 2, rel_tol=1e-12)
    # The standing target (row 3) has no heading: its error counts in full.
    only_still = cross_error.clone()
    only_still[:3] = 0
    assert math.isclose(noise_loss(eps, only_still, target, 0.0).item(), 0.09 / 4 / 2, rel_tol=1e-12)


def test_the_split_turns_with_the_scene():
    g = torch.Generator().manual_seed(1)
    eps, eps_hat = torch.randn(5, 25, 2, generator=g, dtype=torch.float64), torch.randn(5, 25, 2, generator=g, dtype=torch.float64)
    a = 1.1
    r = torch.tensor([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]], dtype=torch.float64)  # v -> v r
    target = history(5, 0.3)
    base = noise_loss(eps, eps_hat, target, 0.2)
    turned = noise_loss(eps @ r, eps_hat @ r, target @ r, 0.2)
    assert math.isclose(base.item(), turned.item(), rel_tol=1e-12)
    u, moving = heading(target @ r)
    assert bool(moving.all())
    assert torch.allclose(u[0], torch.tensor([math.cos(0.3 + a), math.sin(0.3 + a)], dtype=torch.float64))


def test_early_step_weights_have_mean_one_and_favour_the_first_steps():
    from equidiff.loss import early_step_weights
    w = early_step_weights(25, 10, 4.0)
    assert math.isclose(w.mean().item(), 1.0, rel_tol=1e-12)
    assert torch.allclose(w[:10] / w[10:].mean(), torch.full((10,), 4.0, dtype=torch.float64))


def test_step_weights_scale_each_steps_error():
    g = torch.Generator().manual_seed(1)
    eps, eps_hat = torch.randn(5, 25, 2, generator=g), torch.randn(5, 25, 2, generator=g)
    target = history(5, 0.3)
    ones = torch.ones(25)
    assert torch.allclose(noise_loss(eps, eps_hat, target, 1.0, ones), (eps - eps_hat).pow(2).mean())
    assert torch.allclose(noise_loss(eps, eps_hat, target, 0.5, ones), noise_loss(eps, eps_hat, target, 0.5))
    only_first = torch.zeros(25)
    only_first[0] = 25.0
    expected = (eps - eps_hat)[:, 0].pow(2).sum(-1).mean() * 25.0 / 25 / 2
    assert torch.allclose(noise_loss(eps, eps_hat, target, 1.0, only_first), expected)
    # An error only in the last steps costs nothing when those steps have weight 0.
    late_error = eps.clone()
    late_error[:, 10:] += 1.0
    first_ten = torch.cat([torch.ones(10), torch.zeros(15)])
    assert noise_loss(eps, late_error, target, 0.5, first_ten).item() == 0.0
