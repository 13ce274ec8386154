"""Writes the C++/PyTorch parity fixture: a small randomly initialised model (every parameter
random, gates included, so that no block is the identity) and what the PyTorch twin computes
on a few scenes: context, denoiser outputs at several steps and full DDPM / DDIM samples.

usage: make_parity_fixture.py OUT_DIR
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff import sampler, weights                                   # noqa: E402
from equidiff.config import ModelConfig                                  # noqa: E402
from equidiff.model import EquiDiff                                      # noqa: E402

SEED = 20231012


def fixture_config():
    return ModelConfig(hidden_dim=32, channels=32, blocks=2, heads=4, gat_heads=4,
                       max_neighbours=8, parameterisation="cv_residual", future_scale=0.5, gat_edges=5)


def randomise(model, gen):
    with torch.no_grad():
        for name, p in model.named_parameters():
            fan_in = p.shape[-1] if p.dim() > 1 else 1
            scale = 1.0 / np.sqrt(fan_in)
            if "gate" in name or "ln." in name:
                scale = 0.5
            p.copy_(torch.randn(p.shape, generator=gen) * scale)
            if name.endswith("ln.weight") or name.startswith("fuse_in"):
                p.add_(1.0)
            if name.startswith("fuse_out"):   # keep eps_hat O(0.1) so 200 DDPM steps stay finite
                p.mul_(0.03)


def track(gen, start, velocity, n, wobble=0.3):
    steps = velocity * 0.2 + wobble * torch.randn(n, 2, generator=gen) * 0.2
    return (start + torch.cumsum(steps, 0)).double()


def make_scenes(gen):
    """(target (15,2), list of neighbour tracks ending now) in a world frame far from 0."""
    origin = torch.tensor([1250.0, -340.0])
    scenes = []
    specs = [  # neighbour history lengths per scene
        [15, 15, 9, 2],
        [],
        [15, 4, 15, 15, 7, 15, 3, 15],
    ]
    for s, lengths in enumerate(specs):
        vel = torch.tensor([3.0 + 5 * s, 12.0 - 3 * s])
        target = track(gen, origin + 10 * s, vel, 15)
        nbrs = []
        for j, n in enumerate(lengths):
            now = target[-1] + torch.randn(2, generator=gen) * 15
            v = vel + torch.randn(2, generator=gen) * 2
            tr = track(gen, torch.zeros(2), v, n)
            nbrs.append(tr - tr[-1] + now)
        if s == 2:   # a stopped vehicle: speeds under min_speed give a zero turning angle
            nbrs[1] = nbrs[1][-1].repeat(4, 1) + torch.randn(4, 2, generator=gen).double() * 1e-3
        scenes.append((target, nbrs))
    return scenes


def pad(scenes, n_max, t_h, dtype=torch.float32):
    b = len(scenes)
    tgt = torch.stack([t for t, _ in scenes]).to(dtype)
    pos = torch.zeros(b, n_max, t_h, 2, dtype=dtype)
    length = torch.zeros(b, n_max, dtype=torch.long)
    for i, (_, nbrs) in enumerate(scenes):
        for j, tr in enumerate(nbrs):
            pos[i, j, t_h - len(tr):] = tr.to(dtype)
            length[i, j] = len(tr)
    return tgt, pos, length


def main(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    torch.manual_seed(SEED)
    gen = torch.Generator().manual_seed(SEED)
    cfg = fixture_config()
    model = EquiDiff(cfg)
    randomise(model, gen)
    model.eval()
    weights.export(model, os.path.join(out_dir, "parity_weights.safetensors"),
                   {"training_data": "none: random weights for the parity test"})
    scenes = make_scenes(gen)
    tgt, pos, length = pad(scenes, cfg.max_neighbours, cfg.history_len)
    doc = {"weights": "parity_weights.safetensors", "scenes": [], "denoiser": [], "samples": []}
    with torch.inference_mode():
        ctx = model.encode(tgt, pos, length)
        for i, (t, nbrs) in enumerate(scenes):
            doc["scenes"].append({"target": t.float().tolist(),
                                  "neighbours": [n.float().tolist() for n in nbrs],
                                  "context": ctx["c"][i].tolist()})
        for i in range(len(scenes)):
            for k in (0, 1, 57, 123, 199):
                y = torch.randn(1, cfg.future_len, 2, generator=gen)
                eps = model.denoise(y, torch.tensor([k]), model.select(ctx, torch.tensor([i])))
                doc["denoiser"].append({"scene": i, "k": k, "y": y.flatten().tolist(),
                                        "eps": eps.flatten().tolist()})
    for name, steps in (("ddpm", 200), ("ddim", 10)):
        sched = sampler.make_schedule(cfg, name, steps)
        seed = 77
        out = sampler.sample(model, tgt, pos, length, 3, seed, sched)
        doc["samples"].append({"sampler": name, "steps": steps, "seed": seed, "num_samples": 3,
                               "seed_rule": "scene b uses seed + b",
                               "positions": out.reshape(len(scenes), 3, -1).tolist()})
    with open(os.path.join(out_dir, "parity_fixture.json"), "w") as f:
        json.dump(doc, f)
    print(f"wrote {out_dir}/parity_fixture.json")


if __name__ == "__main__":
    main(sys.argv[1])
