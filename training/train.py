"""EquiDiff trainer: Adam (AdamW with "weight_decay"), EMA with warm-up (exported), gradient
clipping, a constant or cosine-decayed rate ("lr_final": equidiff/lr_schedule.py), deterministic
seeds, checkpoint + resume, progress log, augmentation ("mirror_prob", "history_noise_m":
equidiff/augment.py), periodic validation of the EMA model on one or more
validation files (DDIM RMSE and its ratio to constant velocity), and early stopping by export:
best.safetensors is the EMA model with the lowest mean ratio to CV over every validation file and
horizon (selection on validation data only; docs/training.md).

At scale (docs/training-at-scale.md): CUDA when present (--device), bf16 autocast on CUDA
(--precision), data parallel under torchrun (gloo on the CPU, NCCL on CUDA; the same global batch
and schedule for any number of processes, rank 0 logs and writes), memory-mapped dataset files,
DataLoader workers ("loader_workers"), and a "train" entry may be a list of files pooled into one
set (batches shuffled across them).

usage: /usr/bin/python3 training/train.py --config training/configs/NAME.json --out RUN_DIR
       /usr/bin/python3 -m torch.distributed.run --nproc_per_node N training/train.py --config ... --out ...
Re-running the same command resumes from RUN_DIR/checkpoint.pt (any number of processes).
"""
import argparse
import copy
import json
import os
import subprocess
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from equidiff import distributed, provenance, sampler, schedule, weights   # noqa: E402
from equidiff.augment import augment                            # noqa: E402
from equidiff.blas_threads import set_blas_threads              # noqa: E402
from equidiff.config import ModelConfig                         # noqa: E402
from equidiff.dataset import residual_rms                       # noqa: E402
from equidiff.model import EquiDiff                             # noqa: E402
from equidiff.streaming import MappedSceneDataset, open_training_set, step_loader   # noqa: E402
from equidiff.loss import early_step_weights, noise_loss         # noqa: E402
from equidiff.lr_schedule import learning_rate, set_learning_rate   # noqa: E402


def log(out, msg):
    line = f"{time.strftime('%H:%M:%S')} {msg}"
    print(line, flush=True)
    with open(os.path.join(out, "train.log"), "a") as f:
        f.write(line + "\n")


class NoisePredictor(torch.nn.Module):
    """The training forward pass (encode the scenes, predict the noise) as one module's forward,
    which is what DDP hooks to average the gradients."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, target, nbr_pos, nbr_len, xk, k):
        m = self.model
        ctx = m.encode(target, nbr_pos, nbr_len)
        rows = torch.arange(xk.shape[0], device=xk.device)
        return m.denoise(xk, k, m.select(ctx, rows))


def diffusion_loss(net, model, batch, abar, gen, rt, cross_weight=1.0, step_weights=None):
    """Noise-prediction loss on this rank's shard of the global batch. k and eps are drawn for the
    whole global batch on every rank (the same draws as one process), then sharded; the loss is
    the mean over the shard, so with equal shards the averaged gradient is the global mean's.
    cross_weight scales the cross-track part of the error, step_weights each future step's (equidiff/loss.py)."""
    target, nbr_pos, nbr_len, future = batch
    b = target.shape[0]
    k = torch.randint(0, len(abar), (b,), generator=gen)
    eps = torch.randn(future.shape, generator=gen)
    rows = rt.shard(b)
    target, nbr_pos, nbr_len, future, k, eps = (
        t[rows].to(rt.device, non_blocking=True) for t in (target, nbr_pos, nbr_len, future, k, eps))
    x0 = model.to_x0(future, target)
    a = abar.to(rt.device)[k].view(-1, 1, 1)
    xk = a.sqrt() * x0 + (1 - a).sqrt() * eps
    with rt.autocast():
        eps_hat = net(target, nbr_pos, nbr_len, xk, k)
    return noise_loss(eps, eps_hat.float(), target, cross_weight, step_weights)


HORIZONS = (4, 9, 14, 19, 24)   # future indices of 1..5 s


def spread_indices(ds, n):
    """Evenly spread over the split, as the evaluator picks scenes: the split is sorted by
    vehicle, and its first 200 samples are a single vehicle's."""
    n = min(n, len(ds))
    return torch.tensor([i * len(ds) // n for i in range(n)])


def cv_rmse(ds, idx):
    """RMSE at 1..5 s of constant velocity (last 0.2 s) on the validation scenes."""
    target, _, _, future = ds.batch(idx)
    step = target[:, -1] - target[:, -2]
    k = torch.arange(1, future.shape[1] + 1, dtype=target.dtype).view(1, -1, 1)
    err = (target[:, -1:] + k * step[:, None] - future).norm(dim=-1)
    rmse = err.pow(2).mean(0).sqrt()
    return [float(rmse[h]) for h in HORIZONS]


@torch.no_grad()
def validate(model, ds, idx, samples, steps):
    """On the CPU (the sampler's shared noise streams are numpy arrays), as the C++ evaluator."""
    target, nbr_pos, nbr_len, future = ds.batch(idx)
    out = sampler.sample(model, target, nbr_pos, nbr_len, samples, 0, sampler.make_schedule(model.cfg, "ddim", steps))
    err = (out.mean(1) - future).norm(dim=-1)                    # (B, T_f)
    rmse = err.pow(2).mean(0).sqrt()
    return [float(rmse[h]) for h in HORIZONS]


class Validation:
    """The validation files, their evenly spread scenes and constant-velocity yardsticks."""

    def __init__(self, conf):
        self.paths = conf["val"] if isinstance(conf["val"], list) else [conf["val"]]
        self.sets = [MappedSceneDataset(p) for p in self.paths]
        self.idx = [spread_indices(v, conf["val_samples"]) for v in self.sets]
        self.cv = [cv_rmse(v, i) for v, i in zip(self.sets, self.idx)]
        self.draws, self.ddim_steps = conf["val_draws"], conf["val_ddim_steps"]

    def run(self, model, step, out):
        """-> (RMSE@1..5s per file, mean ratio to CV over every file and horizon), logged."""
        rmse = [validate(model, v, i, self.draws, self.ddim_steps) for v, i in zip(self.sets, self.idx)]
        ratios = [r / c for rs, cs in zip(rmse, self.cv) for r, c in zip(rs, cs)]
        for path, r, cv in zip(self.paths, rmse, self.cv):
            log(out, f"step {step} val {os.path.basename(path)} RMSE@1..5s (EMA, DDIM-{self.ddim_steps}, "
                     f"mean of {self.draws}) " + " ".join(f"{x:.2f}" for x in r) +
                     "  / CV " + " ".join(f"{x / c:.3f}" for x, c in zip(r, cv)))
        return rmse, sum(ratios) / len(ratios)


def file_names(entry):
    return [os.path.basename(p) for p in entry] if isinstance(entry, list) else os.path.basename(entry)


def export_metadata(conf, training_data, steps, wall_minutes, val_rmse, val_score):
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    except OSError:
        commit = "unknown"
    return {"training_data": training_data,
            "training_steps": str(steps),
            "training_wall_minutes": f"{wall_minutes:.1f}",
            "git_commit": commit, "trainer_config": json.dumps(conf),
            "validation_rmse_1_5s": json.dumps(val_rmse[0] if len(val_rmse) == 1 else val_rmse),
            "validation_ratio_to_cv": f"{val_score:.4f}"}


def parse_args():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--device", default="auto", help="auto (CUDA when present), cpu or cuda")
    ap.add_argument("--precision", default="auto", help="auto (bf16 autocast on CUDA, fp32 on the CPU), fp32 or bf16")
    ap.add_argument("--loader_workers", type=int, default=None,
                    help="DataLoader worker processes (default: the config's loader_workers, else 0 = "
                         "batches drawn in the training process from its generator, as before)")
    ap.add_argument("--stop_at", type=int, default=None,
                    help="write a checkpoint at this step and exit (the run resumes with the same command)")
    return ap.parse_args()


def missing_init_message(path):
    """Why a config's init weights are absent: experiment checkpoints (training/checkpoints/) are
    not kept in the repository; docs/training.md#re-making-a-checkpoint says how to make one."""
    return (f"init weights {path} not found. Experiment checkpoints are not in the repository: re-make it "
            f"with the config that produced it (docs/training.md#re-making-a-checkpoint), or set \"init\" to "
            f"the shipped weights, model/weights/equidiff-us101.safetensors")


def build_model(conf, train):
    """-> (model, metadata of the weights it starts from)."""
    if conf.get("init"):
        # Fine-tuning: start from exported (EMA) weights. Their config, future_scale included,
        # is kept: the network was trained to predict targets on that scale.
        return weights.load(conf["init"], conf.get("init_config"))
    mcfg = ModelConfig(**conf["model"])
    if mcfg.parameterisation == "cv_residual" and conf.get("future_scale_from_data", True):
        mcfg.future_scale = round(residual_rms(train[0]), 4)
    return EquiDiff(mcfg), {}


def save_checkpoint(path, model, ema, opt, gen, step, wall, best_score, rt):
    torch.save({"model": model.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(),
                "gen": gen.get_state(), "step": step, "wall": wall, "best_score": best_score,
                "world_size": rt.world}, path + ".tmp")
    os.replace(path + ".tmp", path)


def main():
    args = parse_args()
    rt = distributed.start(args.device, args.precision)
    with open(args.config) as f:
        conf = json.load(f)
    if conf.get("init") and not os.path.exists(conf["init"]):
        raise SystemExit(missing_init_message(conf["init"]))   # before any data is read
    if rt.is_main:
        os.makedirs(args.out, exist_ok=True)
    distributed.barrier(rt)
    threads = conf.get("threads", os.cpu_count())
    torch.set_num_threads(threads)
    set_blas_threads(threads)  # torch's count does not reach Debian's OpenBLAS (equidiff/blas_threads.py)
    torch.manual_seed(conf["seed"])
    gen = torch.Generator().manual_seed(conf["seed"])
    train = [open_training_set(p) for p in conf["train"]]
    val = Validation(conf)
    weights_per_set = torch.tensor(conf.get("mix", [1.0] * len(train)), dtype=torch.float64)
    cross_weights = conf.get("cross_track_loss_weight", [1.0] * len(train))
    if len(cross_weights) != len(train):
        raise SystemExit(f"cross_track_loss_weight has {len(cross_weights)} entries for {len(train)} training sets")
    model, init_meta = build_model(conf, train)
    mcfg = model.cfg
    step_weights = early_step_weights(mcfg.future_len, *conf["early_loss_weight"]) if conf.get("early_loss_weight") else None
    init_steps = int(init_meta.get("training_steps", 0))
    init_wall = float(init_meta.get("training_wall_minutes", 0.0))
    model.to(rt.device)
    ema = copy.deepcopy(model)
    if conf.get("weight_decay", 0.0) > 0:
        opt = torch.optim.AdamW(model.parameters(), lr=conf["lr"], weight_decay=conf["weight_decay"])
    else:
        opt = torch.optim.Adam(model.parameters(), lr=conf["lr"])
    best_score = float("inf")
    abar = torch.tensor(schedule.alpha_bars(mcfg), dtype=torch.float32)
    step, wall = 0, 0.0
    ckpt = os.path.join(args.out, "checkpoint.pt")
    if os.path.exists(ckpt):
        state = torch.load(ckpt, map_location="cpu")
        model.load_state_dict(state["model"])
        ema.load_state_dict(state["ema"])
        opt.load_state_dict(state["opt"])
        gen.set_state(state["gen"])
        step, wall = state["step"], state["wall"]
        best_score = state.get("best_score", float("inf"))
        if rt.is_main:
            log(args.out, f"resumed at step {step} ({rt.world} process(es); checkpoint written by "
                          f"{state.get('world_size', 1)})")
    elif rt.is_main:
        log(args.out, f"config {mcfg.to_json()}")
        if conf.get("init"):
            log(args.out, f"initialised from {conf['init']} ({init_steps} steps, {init_wall:.1f} min)")
        log(args.out, f"train samples {[len(d) for d in train]}, mix {conf.get('mix')}, val {[len(v) for v in val.sets]}")
        for path, cv in zip(val.paths, val.cv):
            log(args.out, f"val {os.path.basename(path)} CV (last 0.2 s) RMSE@1..5s " + " ".join(f"{r:.2f}" for r in cv))
    net = distributed.wrap(NoisePredictor(model), rt)

    # What the run trains on is fixed: its record (which hashes the init file) is made once.
    training_data = provenance.training_record([file_names(p) for p in conf["train"]], conf.get("mix"),
                                               [len(d) for d in train], conf.get("init"), init_meta)

    def metadata(rmse, score):   # the export's metadata at the current step and wall time
        return export_metadata(conf, training_data, init_steps + step, init_wall + wall / 60, rmse, score)

    total, bs = conf["steps"], conf["batch"]
    rt.shard(bs)   # fail now, not at the first step, when the batch does not split evenly
    stop_step = total if args.stop_at is None else min(total, args.stop_at)
    workers = conf.get("loader_workers", 0) if args.loader_workers is None else args.loader_workers
    if rt.is_main:
        log(args.out, f"device {rt.device}, {rt.world} process(es), precision {rt.precision}, global batch {bs} "
                      f"({bs // rt.world} per process), loader workers {workers}")
    # workers > 0: each step's batch is drawn from its own (seed, step) generator in the workers;
    # 0: drawn here from the training generator, as the trainer always did (the same bits).
    batches = iter(step_loader(train, weights_per_set, bs, conf["seed"], step, stop_step, workers,
                               pin_memory=rt.device.type == "cuda")) if workers > 0 else None
    t_last, running = time.time(), []
    while step < stop_step:
        t0 = time.time()
        if batches is not None:
            which, batch = next(batches)
        else:
            which = torch.multinomial(weights_per_set, 1, generator=gen).item()
            ds = train[which]
            idx = torch.randint(0, len(ds), (bs,), generator=gen)
            batch = ds.batch(idx)
        model.train()
        batch = augment(batch, gen, conf.get("mirror_prob", 0.0), conf.get("history_noise_m", 0.0))
        loss = diffusion_loss(net, model, batch, abar, gen, rt, cross_weights[int(which)], step_weights)
        set_learning_rate(opt, learning_rate(step, total, conf["lr"], conf.get("lr_final")))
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
            mean_loss = distributed.mean_over_ranks(sum(running) / len(running), rt)
            per_step = (time.time() - t_last) / conf["log_every"]
            if rt.is_main:
                log(args.out, f"step {step}/{total} loss {mean_loss:.4f} {per_step:.3f} s/step wall {wall / 60:.1f} min "
                              f"({bs / per_step:.0f} samples/s)")
            running, t_last = [], time.time()
        if step % conf["checkpoint_every"] == 0 or step == total:
            if rt.is_main:
                best_score = checkpoint(args.out, val, metadata, model, ema, opt, gen, step, wall, best_score, rt)
            distributed.barrier(rt)
        elif step == stop_step:
            if rt.is_main:   # an interruption: the state only, no validation (an uninterrupted run has none here)
                save_checkpoint(ckpt, model, ema, opt, gen, step, wall, best_score, rt)
            distributed.barrier(rt)
    if rt.is_main:
        log(args.out, "done" if step == total else f"stopped at step {step} (--stop_at)")
    distributed.stop(rt)


def checkpoint(out, val, metadata, model, ema, opt, gen, step, wall, best_score, rt):
    """Validation of the EMA model (on a CPU copy), exports, checkpoint; -> best score."""
    ema_cpu = copy.deepcopy(ema).cpu().eval() if rt.device.type != "cpu" else ema.eval()
    rmse, score = val.run(ema_cpu, step, out)
    meta = metadata(rmse, score)
    weights.export(ema_cpu, os.path.join(out, "ema.safetensors"), meta)
    if score < best_score:
        best_score = score
        weights.export(ema_cpu, os.path.join(out, "best.safetensors"), meta)
        log(out, f"step {step} best so far: mean val ratio to CV {score:.4f} -> best.safetensors")
    save_checkpoint(os.path.join(out, "checkpoint.pt"), model, ema, opt, gen, step, wall, best_score, rt)
    return best_score


if __name__ == "__main__":
    main()
