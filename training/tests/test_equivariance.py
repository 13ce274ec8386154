"""The PyTorch twin is SO(2)-equivariant (docs/model.md#equivariance): rotate the scene and the noisy future,
and the denoiser output rotates with them while the context stays the same."""
import math

import pytest
import torch

from equidiff import sampler
from equidiff.config import ModelConfig
from equidiff.model import EquiDiff
from tools.make_parity_fixture import fixture_config, make_scenes, pad, randomise


def rotation(angle):
    c, s = math.cos(angle), math.sin(angle)
    return torch.tensor([[c, s], [-s, c]], dtype=torch.float64)  # acts on row vectors: v R


def rel_err(a, b):
    return ((a - b).norm() / b.norm()).item()


@pytest.fixture(scope="module")
def setup():
    gen = torch.Generator().manual_seed(5)
    torch.manual_seed(5)
    model = EquiDiff(fixture_config()).double()
    randomise(model, gen)
    model.eval()
    scenes = make_scenes(gen)
    return model, scenes


def rotated(scenes, r):
    return [(t @ r, [n @ r for n in nbrs]) for t, nbrs in scenes]


def padded(model, scenes):
    return pad(scenes, model.cfg.max_neighbours, model.cfg.history_len, torch.float64)


@pytest.mark.parametrize("angle", [0.3, 1.7, -2.9, math.pi])
def test_denoiser_rotates_with_the_input(setup, angle):
    model, scenes = setup
    r = rotation(angle)
    gen = torch.Generator().manual_seed(1)
    with torch.inference_mode():
        ctx = model.encode(*padded(model, [(t.double(), [n.double() for n in nb]) for t, nb in scenes]))
        ctx_r = model.encode(*padded(model, rotated(scenes, r)))
        assert rel_err(ctx_r["c"], ctx["c"]) < 1e-5
        rows = torch.arange(len(scenes)).repeat_interleave(4)
        y = torch.randn(len(rows), 25, 2, generator=gen).double()
        k = torch.randint(0, 200, (len(rows),), generator=gen)
        eps = model.denoise(y, k, model.select(ctx, rows))
        eps_r = model.denoise(y @ r, k, model.select(ctx_r, rows))
        assert rel_err(eps_r, eps @ r) < 1e-5


def test_flat_ablation_is_not_equivariant(setup):
    _, scenes = setup
    model = EquiDiff(ModelConfig(**{**fixture_config().__dict__, "variant": "equidiff-eq"})).double()
    randomise(model, torch.Generator().manual_seed(3))
    r = rotation(1.0)
    with torch.inference_mode():
        ctx = model.encode(*padded(model, scenes))
        ctx_r = model.encode(*padded(model, rotated(scenes, r)))
        y = torch.randn(len(scenes), 25, 2).double()
        k = torch.tensor([10] * len(scenes))
        rows = torch.arange(len(scenes))
        eps = model.denoise(y, k, model.select(ctx, rows))
        eps_r = model.denoise(y @ r, k, model.select(ctx_r, rows))
    assert rel_err(eps_r, eps @ r) > 1e-2


def test_full_sample_of_rotated_scene_is_rotated_sample(setup):
    model, scenes = setup
    model = model.float()
    r = rotation(0.8)
    sched = sampler.make_schedule(model.cfg, "ddpm")
    t, p, n = pad(scenes, model.cfg.max_neighbours, model.cfg.history_len)
    rt, rp, rn = pad(rotated(scenes, r), model.cfg.max_neighbours, model.cfg.history_len)
    out = sampler.sample(model, t, p, n, 2, 9, sched).double()
    out_r = sampler.sample(model, rt, rp, rn, 2, 9, sched, noise_rotation=r.float()).double()
    now = t[:, None, -1:, :].double()
    # positions relative to "now" carry the model's output; the world offset only adds rounding
    assert rel_err(out_r - now @ r, (out - now) @ r) < 1e-4
    model.double()
