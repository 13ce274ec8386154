"""posterior_mean_probe: its final-sample mean is the sampler's, and under DDIM the chains' x0_hat
after the last iteration is that final sample (the last DDIM update returns x0_hat itself)."""
import numpy as np
import torch

from equidiff import sampler
from equidiff.model import EquiDiff
from tools.make_parity_fixture import fixture_config, make_scenes, pad, randomise
from tools.posterior_mean_probe import SAMPLES, probe_batch


def make_case(seed=7):
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    model = EquiDiff(fixture_config())
    randomise(model, gen)
    model.eval()
    scenes = make_scenes(gen)
    target, nbr_pos, nbr_len = pad(scenes, model.cfg.max_neighbours, model.cfg.history_len)
    future = target[:, -1:] + torch.randn(len(scenes), model.cfg.future_len, 2, generator=gen).cumsum(1)
    return model, target, nbr_pos, nbr_len, future


def test_final_mean_is_the_samplers_and_the_last_ddim_x0_hat_equals_it():
    model, t, p, l, fut = make_case()
    sched = sampler.make_schedule(model.cfg, "ddim", 5)
    with torch.inference_mode():
        per_iteration, final, cv = probe_batch(model, sched, t, p, l, fut, 3)
        pos = sampler.sample(model, t, p, l, SAMPLES, 3, sched)  # scene b uses stream seed 3 + b
    want = ((pos.mean(1) - fut)[:, (4, 9, 14, 19, 24)] ** 2).sum(-1).sum(0).numpy()
    np.testing.assert_allclose(final, want, rtol=1e-5)
    assert per_iteration.shape == (5, 5)
    np.testing.assert_allclose(per_iteration[-1], final, rtol=1e-4)
    assert (cv > 0).all()
