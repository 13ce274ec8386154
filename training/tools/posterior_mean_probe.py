"""Could a better estimate of the model's mean beat the mean of the 20 final samples?

At each sampler iteration the denoiser's output gives every chain an estimate of the clean future,
x0_hat = (x_k - sqrt(1 - abar_k) eps_hat) / sqrt(abar_k) (sampler.sample's x0_estimates). Averaging
those over the 20 chains is a Rao-Blackwellised estimate of the mean: less sampling noise than the
final samples' average, but only as good as the network is at that noise level. This prints, on a
validation part, the RMSE ratio to CV of the final mean of 20 and of the x0_hat mean after each
iteration (the test parts are not read: docs/evaluation.md, "What the evidence says").

usage: /usr/bin/python3 training/tools/posterior_mean_probe.py WEIGHTS DATA [--scenes 500]
           [--sampler ddim --ddim_steps 20]
"""
import argparse
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff import sampler, weights   # noqa: E402
from equidiff.dataset import SceneDataset  # noqa: E402

HORIZONS = (4, 9, 14, 19, 24)  # 1..5 s at 0.2 s steps
SAMPLES = 20


def squared_errors(pos, truth):
    """Sum over scenes of the squared 2-D error at each horizon."""
    return ((pos - truth)[:, HORIZONS] ** 2).sum(-1).sum(0).numpy()


def probe_batch(model, sched, t, p, l, fut, seed):
    """-> (per-iteration x0_hat-mean errors (I, 5), final-mean errors (5,), CV errors (5,)); scene b
    of the batch uses noise stream seed + b, as sampler.sample."""
    estimates = []
    final = sampler.sample(model, t, p, l, SAMPLES, seed, sched, x0_estimates=estimates)
    per_iteration = np.stack([squared_errors(e.mean(1), fut) for e in estimates])
    steps = torch.arange(1, model.cfg.future_len + 1).view(1, -1, 1)
    cv = t[:, -1].unsqueeze(1) + (t[:, -1] - t[:, -2]).unsqueeze(1) * steps
    return per_iteration, squared_errors(final.mean(1), fut), squared_errors(cv, fut)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("weights")
    ap.add_argument("data")
    ap.add_argument("--scenes", type=int, default=500)
    ap.add_argument("--sampler", default="ddim")
    ap.add_argument("--ddim_steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(os.cpu_count())
    model, _ = weights.load(a.weights)
    ds = SceneDataset(a.data, model.cfg.max_neighbours)
    n = min(a.scenes, len(ds))
    idx = torch.tensor([i * len(ds) // n for i in range(n)])  # evenly spread, as equidiff_eval
    sched = sampler.make_schedule(model.cfg, a.sampler, a.ddim_steps)
    totals = None
    for start in range(0, n, 16):
        b = idx[start:start + 16]
        t, p, l, fut = ds.batch(b)
        part = probe_batch(model, sched, t, p, l, fut, a.seed + start)
        totals = part if totals is None else tuple(x + y for x, y in zip(totals, part))
        print(f"{start + len(b)} / {n} scenes", file=sys.stderr, flush=True)
    per_iteration, final, cv = (np.sqrt(x / n) for x in totals)
    print(f"{os.path.basename(a.data)}, {n} scenes, {a.sampler}{a.ddim_steps if a.sampler == 'ddim' else ''}, "
          f"mean of {SAMPLES}: RMSE ratio to CV at 1 / 2 / 3 / 4 / 5 s\n")
    print("| estimate | 1 s | 2 s | 3 s | 4 s | 5 s |\n| --- | --- | --- | --- | --- | --- |")
    print("| final samples | " + " | ".join(f"{x:.3f}" for x in final / cv) + " |")
    for it, k in enumerate(sched.timesteps):
        if a.sampler == "ddim" or it % 20 == 0 or k < 10:
            print(f"| x0_hat after iteration {it + 1} (k = {k}) | " + " | ".join(f"{x:.3f}" for x in per_iteration[it] / cv) + " |")


if __name__ == "__main__":
    main()
