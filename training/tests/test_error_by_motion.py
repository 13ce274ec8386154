"""error_by_motion.py's split of test scenes: speed over the last second and the change of the 0.2 s
velocity over it, measured on known histories."""
import math
from types import SimpleNamespace

import torch

from tools.error_by_motion import motion, row


def test_speed_and_velocity_change_of_known_histories():
    t = torch.arange(15, dtype=torch.float64)
    steady = torch.stack([5.0 * 0.2 * t, torch.zeros(15, dtype=torch.float64)], -1)       # 5 m/s along x
    # accelerating at 2 m/s^2 from 1 m/s: x = v0 t + a t^2 / 2 at 0.2 s steps
    secs = 0.2 * t
    accelerating = torch.stack([torch.zeros(15, dtype=torch.float64), 1.0 * secs + secs.pow(2)], -1)
    data = SimpleNamespace(target=torch.stack([steady, accelerating]))
    speed, change = motion(data, torch.tensor([0, 1]))
    assert math.isclose(speed[0].item(), 5.0, rel_tol=1e-12)
    assert change[0].item() < 1e-12
    # The 0.2 s displacement grows by a dt^2 per step: over 5 steps the velocity changes by 5 a dt.
    assert math.isclose(change[1].item(), 2.0 * 5 * 0.2, rel_tol=1e-9)


def test_rows_are_rms_over_the_chosen_scenes():
    model = torch.tensor([[1.0, 4.0, 9.0], [9.0, 16.0, 25.0]], dtype=torch.float64)
    keep = torch.tensor([True, False])
    assert row("x", keep, (model,)) == "| x | 1 | 1.00 / 2.00 / 3.00 |"
    assert row("y", torch.tensor([True, True]), (model,)) == "| y | 2 | 2.24 / 3.16 / 4.12 |"
