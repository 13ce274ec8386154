#!/usr/bin/env python3
"""Calibration report: simulated NGSIM-layout traffic side by side with the real subset.

Compares, with one definition for both (positions at 5 Hz, the rate the model sees):
speed, longitudinal acceleration and lateral speed distributions, the lane-change rate, and the
constant-velocity RMSE at 1-5 s on the built dataset samples (the last 0.2 s displacement as
velocity, as docs/evaluation.md#metrics defines it). Writes a markdown report and PNG plots.

usage: calibrate.py --real REAL.txt --real_dataset REAL-train.safetensors
                    --sim NAME=NGSIM.txt=DATASET.safetensors [...] --out_md FILE --out_png_dir DIR
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "training"))
from equidiff.dataset import SceneDataset  # noqa: E402

FT = 0.3048
HORIZONS = (5, 10, 15, 20, 25)            # 5 Hz future steps for 1..5 s
TARGET_BAND = 0.25                        # issue: CV RMSE within +-25 % of the real data's


def kinematics(path):
    """Per-row 5 Hz kinematics of an NGSIM-layout file: speed, longitudinal acceleration, lateral
    speed, and lane changes per vehicle-km. Only even frames (the 5 Hz grid the builder uses)."""
    a = np.loadtxt(path, usecols=(0, 1, 4, 5, 13))
    a = a[(a[:, 1] % 2) == 0]
    a = a[np.lexsort((a[:, 1], a[:, 0]))]
    veh, frame = a[:, 0], a[:, 1]
    x, y, lane = a[:, 2] * FT, a[:, 3] * FT, a[:, 4]
    same = (veh[1:] == veh[:-1]) & (frame[1:] - frame[:-1] == 2)
    vx, vy = (x[1:] - x[:-1]) / 0.2, (y[1:] - y[:-1]) / 0.2
    speed = np.hypot(vx, vy)[same]
    lat = vx[same]
    # Acceleration from consecutive speed pairs of one vehicle.
    both = same[1:] & same[:-1]
    acc = ((vy[1:] - vy[:-1]) / 0.2)[both]
    # Lane changes: a change of Lane_ID among the main lanes that then holds for 1 s (5 points),
    # so that lateral jitter near a lane line is not counted.
    changes, dist = 0, 0.0
    bounds = np.flatnonzero(np.diff(veh)) + 1
    for seg_lane, seg_y in zip(np.split(lane, bounds), np.split(y, bounds)):
        dist += max(0.0, seg_y.max() - seg_y.min())
        cur = seg_lane[0]
        for i in range(1, len(seg_lane)):
            if seg_lane[i] != cur and seg_lane[i] <= 6 and cur <= 6 and np.all(seg_lane[i:i + 5] == seg_lane[i]):
                changes += 1
                cur = seg_lane[i]
            elif seg_lane[i] != cur and (seg_lane[i] > 6 or cur > 6):
                cur = seg_lane[i]
    return {"speed": speed, "acc": acc, "lat": lat, "lane_changes": changes, "vehicle_km": dist / 1000.0,
            "rows": int(len(a) * 2), "vehicles": int(len(np.unique(veh)))}


def cv_rmse(dataset):
    ds = SceneDataset(dataset)
    t = ds.target.double().numpy()
    f = ds.future.double().numpy()
    v = t[:, -1] - t[:, -2]
    out = []
    for h in HORIZONS:
        pred = t[:, -1] + v * h
        out.append(float(np.sqrt(((pred - f[:, h - 1]) ** 2).sum(-1).mean())))
    return out, len(ds)


def summary(k):
    pct = lambda v: [float(np.percentile(v, p)) for p in (5, 25, 50, 75, 95)]
    return {"speed_pct": pct(k["speed"]), "speed_mean": float(k["speed"].mean()),
            "acc_pct": pct(k["acc"]), "acc_std": float(k["acc"].std()),
            "lat_pct": pct(k["lat"]), "lat_std": float(k["lat"].std()),
            "lane_changes_per_vehicle_km": k["lane_changes"] / max(k["vehicle_km"], 1e-9),
            "rows": k["rows"], "vehicles": k["vehicles"]}


def plots(named, cvs, out_dir):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    os.makedirs(out_dir, exist_ok=True)
    specs = [("speed", "speed (m/s)", (0, 32)), ("acc", "longitudinal acceleration (m/s²)", (-5, 5)),
             ("lat", "lateral speed (m/s)", (-2, 2))]
    fig, axes = plt.subplots(1, 4, figsize=(18, 4))
    for ax, (key, label, rng) in zip(axes, specs):
        for name, k in named.items():
            ax.hist(np.clip(k[key], *rng), bins=80, range=rng, density=True, histtype="step", lw=1.5, label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("density")
        if key == "lat":
            ax.set_yscale("log")
        ax.legend(fontsize=8)
    ax = axes[3]
    hs = [h / 5 for h in HORIZONS]
    for name, (rmse, _) in cvs.items():
        ax.plot(hs, rmse, marker="o", label=name)
    real = cvs[next(iter(cvs))][0]
    ax.fill_between(hs, [r * (1 - TARGET_BAND) for r in real], [r * (1 + TARGET_BAND) for r in real],
                    color="grey", alpha=0.2, label="real ±25 %")
    ax.set_xlabel("horizon (s)")
    ax.set_ylabel("CV RMSE (m)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = os.path.join(out_dir, "simulation-calibration.png")
    fig.savefig(path, dpi=90)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", required=True)
    ap.add_argument("--real_dataset", required=True)
    ap.add_argument("--sim", action="append", default=[], help="NAME=NGSIM_FILE=DATASET_FILE")
    ap.add_argument("--out_md", required=True)
    ap.add_argument("--out_json", default="")
    ap.add_argument("--out_png_dir", required=True)
    args = ap.parse_args()
    named, cvs = {}, {}
    print("real subset ...", file=sys.stderr)
    named["real US-101 subset"] = kinematics(args.real)
    cvs["real US-101 subset"] = cv_rmse(args.real_dataset)
    for spec in args.sim:
        name, txt, ds = spec.split("=")
        print(f"{name} ...", file=sys.stderr)
        named[name] = kinematics(txt)
        cvs[name] = cv_rmse(ds)
    png = plots(named, cvs, args.out_png_dir)
    real_cv = cvs["real US-101 subset"][0]
    report = {name: dict(summary(k), cv_rmse=cvs[name][0], samples=cvs[name][1],
                         cv_ratio_to_real=[c / r for c, r in zip(cvs[name][0], real_cv)])
              for name, k in named.items()}
    f2 = lambda v: " / ".join(f"{x:.2f}" for x in v)
    lines = ["| data | vehicles | samples | speed p5/p25/p50/p75/p95 (m/s) | accel std (m/s²) | lateral speed std (m/s) "
             "| lane changes per veh-km | CV RMSE 1/2/3/4/5 s (m) | ratio to real | within ±25 % |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in report.items():
        ok = all(abs(x - 1) <= TARGET_BAND for x in r["cv_ratio_to_real"])
        lines.append(f"| {name} | {r['vehicles']} | {r['samples']} | {f2(r['speed_pct'])} | {r['acc_std']:.2f} | "
                     f"{r['lat_std']:.3f} | {r['lane_changes_per_vehicle_km']:.2f} | {f2(r['cv_rmse'])} | "
                     f"{f2(r['cv_ratio_to_real'])} | {'yes' if ok else 'no'} |")
    with open(args.out_md, "w") as f:
        f.write("\n".join(lines) + "\n")
    if args.out_json:
        with open(args.out_json, "w") as f:
            json.dump(report, f, indent=1)
    print("\n".join(lines))
    print(f"plot: {png}", file=sys.stderr)


if __name__ == "__main__":
    main()
