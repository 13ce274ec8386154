"""EquiDiff trainer: Adam, EMA with warm-up (exported), gradient clipping, deterministic seeds,
checkpoint + resume, progress log, periodic validation (loss and DDIM RMSE with the EMA model).

usage: /usr/bin/python3 training/train.py --config training/configs/NAME.json --out RUN_DIR
Re-running the same command resumes from RUN_DIR/checkpoint.pt.
"""
import argparse
import copy
import json
import math
import os
import subprocess
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from equidiff import sampler, schedule, weights            # noqa: E402
from equidiff.config import ModelConfig                      # noqa: E402
from equidiff.dataset import SceneDataset, residual_rms      # noqa: E402
from equidiff.model import EquiDiff                          # noqa: E402


def log(out, msg):
    line = f"{time.strftime('%H:%M:%S')} {msg}"
    print(line, flush=True)
    with open(os.path.join(out, "train.log"), "a") as f:
        f.write(line + "\n")


def loss_fn(model, batch, abar, gen):
    target, nbr_pos, nbr_len, future = batch
    x0 = model.to_x0(future, target)
    k = torch.randint(0, len(abar), (x0.shape[0],), generator=gen)
    eps = torch.randn(x0.shape, generator=gen)
    a = abar[k].view(-1, 1, 1)
    xk = a.sqrt() * x0 + (1 - a).sqrt() * eps
    ctx = model.encode(target, nbr_pos, nbr_len)
    eps_hat = model.denoise(xk, k, model.select(ctx, torch.arange(x0.shape[0])))
    return (eps - eps_hat).pow(2).mean()


@torch.no_grad()
def validate(model, ds, n, samples, steps):
    # Evenly spread over the split, as the evaluator picks scenes: the split is sorted by vehicle,
    # and its first 200 samples are a single vehicle's.
    n = min(n, len(ds))
    idx = torch.tensor([i * len(ds) // n for i in range(n)])
    target, nbr_pos, nbr_len, future = ds.batch(idx)
    out = sampler.sample(model, target, nbr_pos, nbr_len, samples, 0, sampler.make_schedule(model.cfg, "ddim", steps))
    err = (out.mean(1) - future).norm(dim=-1)                    # (B, T_f)
    rmse = err.pow(2).mean(0).sqrt()
    return [float(rmse[h]) for h in (4, 9, 14, 19, 24)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    with open(args.config) as f:
        conf = json.load(f)
    os.makedirs(args.out, exist_ok=True)
    torch.set_num_threads(conf.get("threads", os.cpu_count()))
    torch.manual_seed(conf["seed"])
    gen = torch.Generator().manual_seed(conf["seed"])
    train = [SceneDataset(p) for p in conf["train"]]
    val = SceneDataset(conf["val"])
    weights_per_set = torch.tensor(conf.get("mix", [1.0] * len(train)), dtype=torch.float64)
    init_meta = {}
    if conf.get("init"):
        # Fine-tuning: start from exported (EMA) weights. Their config, future_scale included,
        # is kept: the network was trained to predict targets on that scale.
        model, init_meta = weights.load(conf["init"], conf.get("init_config"))
        mcfg = model.cfg
    else:
        mcfg = ModelConfig(**conf["model"])
        if mcfg.parameterisation == "cv_residual" and conf.get("future_scale_from_data", True):
            mcfg.future_scale = round(residual_rms(train[0]), 4)
        model = EquiDiff(mcfg)
    init_steps = int(init_meta.get("training_steps", 0))
    init_wall = float(init_meta.get("training_wall_minutes", 0.0))
    ema = copy.deepcopy(model)
    opt = torch.optim.Adam(model.parameters(), lr=conf["lr"])
    abar = torch.tensor(schedule.alpha_bars(mcfg), dtype=torch.float32)
    step, wall = 0, 0.0
    ckpt = os.path.join(args.out, "checkpoint.pt")
    if os.path.exists(ckpt):
        state = torch.load(ckpt)
        model.load_state_dict(state["model"])
        ema.load_state_dict(state["ema"])
        opt.load_state_dict(state["opt"])
        gen.set_state(state["gen"])
        step, wall = state["step"], state["wall"]
        log(args.out, f"resumed at step {step}")
    else:
        log(args.out, f"config {mcfg.to_json()}")
        if conf.get("init"):
            log(args.out, f"initialised from {conf['init']} ({init_steps} steps, {init_wall:.1f} min)")
        log(args.out, f"train samples {[len(d) for d in train]}, mix {conf.get('mix')}, val {len(val)}")
    total, bs = conf["steps"], conf["batch"]
    t_last, running = time.time(), []
    while step < total:
        t0 = time.time()
        which = torch.multinomial(weights_per_set, 1, generator=gen).item()
        ds = train[which]
        idx = torch.randint(0, len(ds), (bs,), generator=gen)
        model.train()
        loss = loss_fn(model, ds.batch(idx), abar, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), conf["clip"])
        opt.step()
        # EMA warm-up from scratch; a fine-tune starts from trained weights, so full decay at once.
        decay = conf["ema"] if conf.get("init") else min(conf["ema"], (1 + step) / (10 + step))
        with torch.no_grad():
            for pe, pm in zip(ema.parameters(), model.parameters()):
                pe.mul_(decay).add_(pm, alpha=1 - decay)
        step += 1
        wall += time.time() - t0
        running.append(loss.item())
        if step % conf["log_every"] == 0:
            log(args.out, f"step {step}/{total} loss {sum(running) / len(running):.4f} "
                          f"{(time.time() - t_last) / conf['log_every']:.3f} s/step wall {wall / 60:.1f} min")
            running, t_last = [], time.time()
        if step % conf["checkpoint_every"] == 0 or step == total:
            torch.save({"model": model.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(),
                        "gen": gen.get_state(), "step": step, "wall": wall}, ckpt + ".tmp")
            os.replace(ckpt + ".tmp", ckpt)
            ema.eval()
            rmse = validate(ema, val, conf["val_samples"], conf["val_draws"], conf["val_ddim_steps"])
            log(args.out, f"step {step} val RMSE@1..5s (EMA, DDIM-{conf['val_ddim_steps']}, mean of "
                          f"{conf['val_draws']}) " + " ".join(f"{r:.2f}" for r in rmse))
            try:
                commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                        text=True, cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
            except OSError:
                commit = "unknown"
            weights.export(ema, os.path.join(args.out, "ema.safetensors"), {
                "training_data": json.dumps({"train": [os.path.basename(p) for p in conf["train"]],
                                             "mix": conf.get("mix"), "samples": [len(d) for d in train],
                                             "initialised_from": init_meta.get("training_data")}),
                "training_steps": str(init_steps + step),
                "training_wall_minutes": f"{init_wall + wall / 60:.1f}",
                "git_commit": commit, "trainer_config": json.dumps(conf),
                "validation_rmse_1_5s": json.dumps(rmse)})
    log(args.out, "done")


if __name__ == "__main__":
    main()
