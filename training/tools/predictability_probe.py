"""How predictable is the future from what the model sees?  Deterministic regressors trained on
the same train split and scored on the same test scenes as the evaluator, as a yardstick for
EquiDiff's RMSE (mean of 20 samples estimates the conditional mean, which is what an MSE
regressor learns directly).

Everything is expressed in the target's heading frame (x along its mean velocity over the last
1 s), so the regressors need not learn rotation. Rows:
  cv_last, cv_mean_1s   the two CV baselines of docs/evaluation.md
  ridge_own             ridge regression on the target's 14 history offsets
  mlp_own               MLP on the same
  mlp_own_nbrs          MLP on the target's offsets + the nearest K neighbours (relative position
                        now and last-1 s mean velocity, in the heading frame, nearest first)

usage: /usr/bin/python3 training/tools/predictability_probe.py --train D [D ...] --val D [D ...] --test D \
           [--scenes 1000] [--steps 4000] [--ridge_only] [--json out.json]
Several --train (and --val) files are pooled, as the trainer mixes sources: a linear fit to two
sites whose histories differ in character can be worse on each than a fit to either alone.
"""
import argparse
import json
import math
import os
import sys
import time

import torch
from torch import nn

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff.dataset import SceneDataset              # noqa: E402

HORIZONS = (4, 9, 14, 19, 24)
K_NEIGHBOURS = 6


def heading_frame(ds, idx):
    """Rotation (n, 2, 2) taking world vectors to the target's heading frame: v @ R."""
    t = ds.target[idx].double()
    v = (t[:, -1] - t[:, -6]) / 5
    ang = torch.atan2(v[:, 1], v[:, 0])
    c, s = ang.cos(), ang.sin()
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


def features(ds, idx):
    t = ds.target[idx].double()
    now = t[:, -1:]
    rot = heading_frame(ds, idx)
    own = ((t[:, 1:] - t[:, :-1]) @ rot).flatten(1)                      # (n, 28)
    pos = ds.nbr_pos[idx].double()
    ln = ds.nbr_len[idx]
    rel = (pos[:, :, -1] - now) @ rot                                    # (n, N, 2)
    span = ln.clamp(min=2).clamp(max=6) - 1
    back = pos.gather(2, (pos.shape[2] - 1 - span)[..., None, None].expand(-1, -1, 1, 2)).squeeze(2)
    vel = ((pos[:, :, -1] - back) / span[..., None]) @ rot
    dist = rel.norm(dim=-1).masked_fill(ln == 0, math.inf)
    order = dist.argsort(1)[:, :K_NEIGHBOURS]
    g = lambda x: x.gather(1, order[..., None].expand(-1, -1, x.shape[-1]))   # noqa: E731
    present = torch.isfinite(dist.gather(1, order)).double()[..., None]
    nb = torch.cat([g(rel) / 10 * present, g(vel) * present, present], -1).flatten(1)
    truth = ((ds.future[idx].double() - now) @ rot).flatten(1)            # (n, 50), heading frame
    return own, nb, truth, rot


def rmse_rows(pred, truth):
    e = (pred.reshape(-1, 25, 2) - truth.reshape(-1, 25, 2)).norm(dim=-1)
    return [e[:, h].pow(2).mean().sqrt().item() for h in HORIZONS]


def cv(ds, idx, window):
    t = ds.target[idx].double()
    rot = heading_frame(ds, idx)
    v = (((t[:, -1] - t[:, -1 - window]) / window)[:, None] @ rot).squeeze(1)
    steps = torch.arange(1, 26, dtype=torch.float64)
    return (steps[None, :, None] * v[:, None, :]).flatten(1)


def ridge(x, y, lam=1e-2):
    x1 = torch.cat([x, torch.ones(len(x), 1, dtype=x.dtype)], 1)
    a = x1.T @ x1 + lam * len(x) * torch.eye(x1.shape[1], dtype=x.dtype)
    w = torch.linalg.solve(a, x1.T @ y)
    return lambda z: torch.cat([z, torch.ones(len(z), 1, dtype=z.dtype)], 1) @ w


def mlp(x, y, steps, seed, label, val=None):
    """MSE regressor; with val = (x, y) the weights of the best validation score are kept
    (early stopping: the train split has only a few hundred vehicles)."""
    torch.manual_seed(seed)
    mu, sd = x.mean(0), x.std(0) + 1e-6
    ys = y.std() + 1e-6
    net = nn.Sequential(nn.Linear(x.shape[1], 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(),
                        nn.Linear(256, y.shape[1]))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    xf, yf = ((x - mu) / sd).float(), (y / ys).float()
    t0 = time.time()
    best, best_state = math.inf, None
    for step in range(steps):
        b = torch.randint(0, len(xf), (512,))
        loss = (net(xf[b]) - yf[b]).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % 250 == 0 or step == steps - 1:
            msg = ""
            if val is not None:
                with torch.no_grad():
                    v = (net(((val[0] - mu) / sd).float()).double() * ys - val[1]).pow(2).mean().item()
                if v < best:
                    best, best_state = v, {k: t.clone() for k, t in net.state_dict().items()}
                msg = f" val mse {v:.3f}"
            print(f"  {label}: step {step + 1}/{steps} loss {loss.item():.4f}{msg} {time.time() - t0:.0f} s",
                  file=sys.stderr, flush=True)
    if best_state is not None:
        net.load_state_dict(best_state)
    net.eval()
    return lambda z: net(((z - mu) / sd).float()).double() * ys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--train", required=True, nargs="+", help="one or more train parts, pooled")
    ap.add_argument("--val", required=True, nargs="+", help="for early stopping and the ridge penalty")
    ap.add_argument("--test", required=True)
    ap.add_argument("--scenes", type=int, default=1000, help="evenly spread test scenes, as equidiff_eval picks them")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ridge_only", action="store_true", help="CV and ridge rows only (no MLPs)")
    ap.add_argument("--json", default="")
    a = ap.parse_args()
    torch.set_num_threads(1)
    te = SceneDataset(a.test)
    n = min(a.scenes, len(te))
    te_idx = torch.tensor([i * len(te) // n for i in range(n)])
    own_te, nb_te, y_te, _ = features(te, te_idx)
    # Regressors predict the residual over CV (last displacement), so "learn nothing" means CV.
    own_tr, nb_tr, y_tr, cv_tr = pooled(a.train, lambda d: torch.arange(len(d)))
    own_va, nb_va, y_va, cv_va = pooled(a.val, val_pick)
    cv_te = cv(te, te_idx, 1)
    r_tr, r_va = y_tr - cv_tr, y_va - cv_va
    rows = {"cv_last": rmse_rows(cv_te, y_te), "cv_mean_1s": rmse_rows(cv(te, te_idx, 5), y_te)}
    rows["ridge_own"] = rmse_rows(cv_te + fit_ridge(own_tr, r_tr, own_va, r_va)(own_te), y_te)
    if a.ridge_only:
        return write(a, rows, n, len(own_tr))
    rows["mlp_own"] = rmse_rows(cv_te + mlp(own_tr, r_tr, a.steps, a.seed, "mlp_own", (own_va, r_va))(own_te), y_te)
    both_tr, both_va, both_te = (torch.cat(p, 1) for p in ((own_tr, nb_tr), (own_va, nb_va), (own_te, nb_te)))
    fit = mlp(both_tr, r_tr, a.steps, a.seed, "mlp_own_nbrs", (both_va, r_va))
    rows["mlp_own_nbrs"] = rmse_rows(cv_te + fit(both_te), y_te)
    # The same MLP scored on train scenes: a small gap means the limit is information, not over-fitting.
    m = min(n, len(own_tr))
    sub = torch.tensor([i * len(own_tr) // m for i in range(m)])
    rows["mlp_own_nbrs_on_train"] = rmse_rows(cv_tr[sub] + fit(both_tr[sub]), y_tr[sub])
    write(a, rows, n, len(own_tr))


def val_pick(d):
    """The validation samples used for early stopping and the ridge penalty: at most ~4000, spread."""
    return torch.arange(0, len(d), max(1, len(d) // 4000))


def fit_ridge(x_tr, r_tr, x_va, r_va):
    """Ridge of the residual over CV, its penalty chosen on the validation samples."""
    lam = min((1e-4, 1e-3, 1e-2, 1e-1), key=lambda l: (ridge(x_tr, r_tr, l)(x_va) - r_va).pow(2).mean())
    return ridge(x_tr, r_tr, lam)


def pooled(paths, pick):
    """Features, truth and CV of every chosen sample of the files, concatenated."""
    parts = []
    for p in paths:
        d = SceneDataset(p)
        idx = pick(d)
        own, nb, y, _ = features(d, idx)
        parts.append((own, nb, y, cv(d, idx, 1)))
    return tuple(torch.cat(x) for x in zip(*parts))


def write(a, rows, n, train_samples):
    names = [os.path.basename(p) for p in a.train]
    out = {"train": names[0] if len(names) == 1 else " + ".join(names), "test": os.path.basename(a.test),
           "scenes": n, "train_samples": train_samples, "steps": a.steps, "neighbours_used": K_NEIGHBOURS,
           "rmse_1_to_5s": rows}
    print("| predictor | 1 s | 2 s | 3 s | 4 s | 5 s |\n|---|---|---|---|---|---|")
    for k, v in rows.items():
        print(f"| {k} | " + " | ".join(f"{x:.2f}" for x in v) + " |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
