"""The learning-rate schedule (equidiff/lr_schedule.py): constant by default, a monotone half cosine from
lr to lr_final otherwise, reaching both ends, and applied to every parameter group."""
import pytest
import torch

from equidiff.lr_schedule import learning_rate, set_learning_rate


def test_constant_without_a_final_rate():
    assert all(learning_rate(s, 100, 5e-5) == 5e-5 for s in range(100))


def test_cosine_runs_from_lr_to_lr_final_monotonically():
    rates = [learning_rate(s, 1000, 5e-5, 1e-6) for s in range(1000)]
    assert rates[0] == pytest.approx(5e-5)
    assert rates[-1] == pytest.approx(1e-6)
    assert rates[500] == pytest.approx((5e-5 + 1e-6) / 2, rel=1e-2)
    assert all(a >= b for a, b in zip(rates, rates[1:]))


def test_a_step_past_the_end_keeps_the_final_rate():
    assert learning_rate(5000, 1000, 5e-5, 0.0) == pytest.approx(0.0)


def test_set_learning_rate_reaches_every_group():
    a, b = torch.nn.Parameter(torch.zeros(1)), torch.nn.Parameter(torch.zeros(1))
    opt = torch.optim.AdamW([{"params": [a]}, {"params": [b], "lr": 1.0}], lr=0.5)
    set_learning_rate(opt, 1e-3)
    assert [g["lr"] for g in opt.param_groups] == [1e-3, 1e-3]
