"""PyTorch-side evaluation, for cross-checking the C++ evaluator: the same scenes (evenly
spread, as equidiff_eval picks them), the same noise streams, the same metrics.

usage: /usr/bin/python3 training/evaluate.py --weights W --data D --max_scenes 200 \
           [--sampler ddim --ddim_steps 20] [--rotate] [--json out.json] [--compare cpp.json]
"""
import argparse
import json
import math
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from equidiff import calibration, safetensors_io, sampler, weights  # noqa: E402
from equidiff.dataset import SceneDataset              # noqa: E402

HORIZONS = (4, 9, 14, 19, 24)


def kde_nll(points, y):
    """As eval/src/metrics.cc: Scott bandwidth on the sample covariance + 1e-4 m^2 floor."""
    n = points.shape[0]
    c = torch.cov(points.T.double()) if n > 1 else torch.zeros(2, 2, dtype=torch.float64)
    c = c * n ** (-2.0 / 6.0) + 1e-4 * torch.eye(2, dtype=torch.float64)
    d = (y.double() - points.double())
    e = -0.5 * (d @ torch.linalg.inv(c) * d).sum(-1)
    return -(torch.logsumexp(e, 0) - math.log(n) - math.log(2 * math.pi) - 0.5 * torch.logdet(c)).item()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--max_scenes", type=int, default=200)
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--sampler", default="ddpm")
    ap.add_argument("--ddim_steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rotate", action="store_true",
                    help="turn every scene, its ground truth and its noise by a random angle about the target (as "
                         "equidiff_eval --rotate: an equivariant model's metrics stay the same)")
    ap.add_argument("--json", default="", help="write the results here")
    ap.add_argument("--compare", help="equidiff_eval JSON to compare with")
    ap.add_argument("--calibration", default="weights", choices=["weights", "none"],
                    help="the spread calibration applied to the samples before any metric, as equidiff_eval "
                         "--calibration: 'weights' (the weights' metadata, as the server does) or 'none'")
    a = ap.parse_args()
    torch.set_num_threads(os.cpu_count())
    model, _ = weights.load(a.weights)
    ds = SceneDataset(a.data, model.cfg.max_neighbours)
    n = min(a.max_scenes, len(ds))
    idx = torch.tensor([i * len(ds) // n for i in range(n)])
    sched = sampler.make_schedule(model.cfg, a.sampler, a.ddim_steps)
    angles = torch.rand(n, generator=torch.Generator().manual_seed(a.seed)) * 2 * math.pi
    truth = ds.future[idx].double()
    outs = []
    for start in range(0, n, 32):
        b = idx[start:start + 32]
        t, p, l, _ = ds.batch(b)
        if a.rotate:
            ang = angles[start:start + 32]
            rot = torch.stack([torch.stack([ang.cos(), ang.sin()], -1), torch.stack([-ang.sin(), ang.cos()], -1)], -2)
            c = t[:, -1:].clone()                                 # rotate about the target now: v -> (v - c) R + c
            t = (t - c) @ rot + c
            p = (p - c[:, None]) @ rot[:, None] + c[:, None]
            truth[start:start + 32] = ((truth[start:start + 32] - c.double()) @ rot.double() + c.double())
        rotation = rot if a.rotate else None
        outs.append(sampler.sample(model, t, p, l, a.samples, a.seed + start, sched, noise_rotation=rotation).double())
        print(f"\r{min(start + 32, n)} / {n} scenes", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    samples = torch.cat(outs)                                   # (n, S, T_f, 2)
    if a.calibration == "weights":
        cal = calibration.from_metadata(safetensors_io.load(a.weights)[1])
        histories = []
        for start in range(0, n, 32):  # the (possibly rotated) histories, as sampled above
            t = ds.batch(idx[start:start + 32])[0]
            if a.rotate:
                ang = angles[start:start + 32]
                rot = torch.stack([torch.stack([ang.cos(), ang.sin()], -1), torch.stack([-ang.sin(), ang.cos()], -1)], -2)
                c = t[:, -1:].clone()
                t = (t - c) @ rot + c
            histories.append(t)
        samples = calibration.apply(cal, torch.cat(histories), samples, model.cfg.dt)
    one = (samples[:, 0] - truth).norm(dim=-1)
    mean = (samples.mean(1) - truth).norm(dim=-1)
    dist = (samples - truth[:, None]).norm(dim=-1)             # (n, S, T_f)
    res = {"one_sample": {"rmse": [one[:, h].pow(2).mean().sqrt().item() for h in HORIZONS]},
           "mean_of_samples": {"rmse": [mean[:, h].pow(2).mean().sqrt().item() for h in HORIZONS],
                               "mean_l2": [mean[:, h].mean().item() for h in HORIZONS]},
           "min_ade": dist.mean(-1).min(1).values.mean().item(),
           "min_fde": dist[..., -1].min(1).values.mean().item(),
           "miss_rate": (dist[..., -1].min(1).values > 2.0).double().mean().item(),
           "nll": [sum(kde_nll(samples[i, :, h], truth[i, h]) for i in range(n)) / n for h in HORIZONS]}
    res["settings"] = {"weights": os.path.basename(a.weights), "data": os.path.basename(a.data), "scenes": n,
                       "samples": a.samples, "sampler": a.sampler, "ddim_steps": a.ddim_steps, "rotate": a.rotate,
                       "variant": model.cfg.variant, "evaluator": "PyTorch twin (training/evaluate.py)"}
    print(json.dumps(res, indent=1))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)
    if a.compare:
        cpp = json.load(open(a.compare))["equidiff"]
        worst = 0.0
        for key in ("one_sample", "mean_of_samples"):
            for x, y in zip(res[key]["rmse"], cpp[key]["rmse"]):
                worst = max(worst, abs(x - y))
        for key in ("min_ade", "min_fde"):
            worst = max(worst, abs(res[key] - cpp[key]))
        print(f"largest difference to the C++ evaluator: {worst:.2e} m")
        sys.exit(0 if worst < 1e-2 else 1)


if __name__ == "__main__":
    main()
