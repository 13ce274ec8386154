"""Where does the model lose to a linear fit of the target's own history? RMSE at 1, 2 and 3 s of
EquiDiff (per-scene errors from `equidiff_eval --scenes_json`), of the ridge regression of
predictability_probe.py (fitted on the set's train part, its penalty chosen on the val part) and of
CV, on the same test scenes, split by the target's speed and by how much its velocity changed over
the last second.
usage: error_by_motion.py SET SCENES_JSON     (SET: build/datasets/SET-{train,val,test}.safetensors)"""
import json
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff.dataset import SceneDataset              # noqa: E402
from tools import predictability_probe as probe        # noqa: E402

HORIZONS = (4, 9, 14)   # 1, 2, 3 s


def ridge_errors(name, test_idx):
    """-> per-scene squared error (n, 3) of the probe's ridge fit at 1-3 s, and the test set."""
    part = lambda s: f"build/datasets/{name}-{s}.safetensors"   # noqa: E731
    own_tr, _, y_tr, cv_tr = probe.pooled([part("train")], lambda d: torch.arange(len(d)))
    own_va, _, y_va, cv_va = probe.pooled([part("val")], probe.val_pick)
    te = SceneDataset(part("test"))
    own_te, _, y_te, _ = probe.features(te, test_idx)
    pred = probe.cv(te, test_idx, 1) + probe.fit_ridge(own_tr, y_tr - cv_tr, own_va, y_va - cv_va)(own_te)
    err = (pred.reshape(-1, 25, 2) - y_te.reshape(-1, 25, 2)).pow(2).sum(-1)
    return err[:, list(HORIZONS)], te


def motion(te, idx):
    """Speed over the last 1 s (m/s), and how much the 0.2 s velocity vector changed over it (m/s^2)."""
    t = te.target[idx].double()
    speed = (t[:, -1] - t[:, -6]).norm(dim=-1)
    accel = ((t[:, -1] - t[:, -2]) - (t[:, -6] - t[:, -7])).norm(dim=-1) / 0.2
    return speed, accel


def row(label, keep, errs):
    cells = [" / ".join(f"{e[keep, h].mean().sqrt().item():.2f}" for h in range(3)) for e in errs]
    return f"| {label} | {int(keep.sum())} | " + " | ".join(cells) + " |"


def main(name, scenes_json):
    with open(scenes_json) as f:
        scenes = json.load(f)
    idx = torch.tensor([s["index"] for s in scenes])
    ridge, te = ridge_errors(name, idx)
    model = torch.tensor([s["model_sq"][:3] for s in scenes], dtype=torch.float64)
    cv = torch.tensor([s["cv_sq"][:3] for s in scenes], dtype=torch.float64)
    errs = (model, ridge, cv)
    speed, accel = motion(te, idx)
    median, p90 = accel.quantile(torch.tensor([0.5, 0.9], dtype=accel.dtype)).tolist()
    print(f"{name}, {len(scenes)} test scenes; RMSE at 1 / 2 / 3 s in metres\n")
    print("| scenes | n | EquiDiff | ridge, own history | CV |\n| --- | --- | --- | --- | --- |")
    print(row("all", torch.ones_like(speed, dtype=torch.bool), errs))
    for lo, hi in ((0, 2), (2, 5), (5, 10), (10, 99)):
        keep = (speed >= lo) & (speed < hi)
        if keep.any():
            print(row(f"speed {lo}–{hi} m/s", keep, errs))
    print(row(f"velocity change below the median ({median:.2f} m/s²)", accel < median, errs))
    print(row(f"velocity change from the median to the 90th percentile ({p90:.2f} m/s²)", (accel >= median) & (accel < p90), errs))
    print(row("velocity change above the 90th percentile", accel >= p90, errs))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
