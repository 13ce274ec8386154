"""Markdown table: equidiff_eval JSONs on NGSIM (one per period's test file) pooled, next to the
paper's table (RMSE in m at 1..5 s).
usage: paper_comparison.py EVAL.json [EVAL.json ...] > TABLE.md

Pooling: each file's mean squared error at a horizon weighs by the number of samples in its test
file (its scenes are spread evenly over the file), so the pooled RMSE estimates the RMSE over
every test sample, as a single table over the whole test split does.
The paper's numbers: EquiDiff (ITSC 2023), "Comparison of RMSE for 5s Trajectory Prediction", on
NGSIM US-101 + I-80 with CS-LSTM's protocol (docs/training-at-scale.md).
"""
import json
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff.streaming import read_safetensors_header  # noqa: E402

PAPER = [("CV (paper)", [0.73, 1.78, 3.13, 4.78, 6.68]),
         ("CS-LSTM (paper)", [0.61, 1.27, 2.09, 3.10, 4.37]),
         ("EquiDiff (paper)", [0.55, 1.21, 1.92, 3.03, 4.01])]


def row(name, values):
    return f"| {name} | " + " | ".join(f"{v:.2f}" for v in values) + " |"


def file_samples(path):
    layout, _ = read_safetensors_header(path)
    return layout["target"][0][0]


def pooled(evals, weights, pick):
    total = sum(weights)
    return [math.sqrt(sum(w * pick(ev)[h] ** 2 for ev, w in zip(evals, weights)) / total) for h in range(5)]


def main(paths):
    evals = [json.load(open(p)) for p in paths]
    weights = [file_samples(ev["data"]) for ev in evals]
    n = evals[0]["samples_per_scene"]
    sampler = evals[0]["sampler"]
    mean = lambda ev: ev["equidiff"]["mean_of_samples"]["rmse"]   # noqa: E731
    one = lambda ev: ev["equidiff"]["one_sample"]["rmse"]          # noqa: E731
    cv = lambda ev: ev["cv_last_displacement"]["rmse"]             # noqa: E731
    print(f"Weights {os.path.basename(evals[0]['weights'])}; {len(evals)} test file(s), "
          f"{sum(ev['scenes'] for ev in evals)} scenes in all, {n} samples each ({sampler}).\n")
    print("| method | RMSE 1 s | 2 s | 3 s | 4 s | 5 s |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, values in PAPER:
        print(row(name, values))
    print(row("CV, last 0.2 s displacement (these scenes, pooled)", pooled(evals, weights, cv)))
    print(row(f"EquiDiff {sampler}, one sample (this run, pooled)", pooled(evals, weights, one)))
    ours = pooled(evals, weights, mean)
    print(row(f"EquiDiff {sampler}, mean of {n} (this run, pooled)", ours))
    for ev, w in zip(evals, weights):
        print(row(f"EquiDiff, mean of {n}: {os.path.basename(ev['data'])} ({ev['scenes']} of {w} scenes)", mean(ev)))
    cv5, paper5 = pooled(evals, weights, cv)[4], PAPER[2][1][4]
    print(f"\n5 s: this run / paper EquiDiff = {ours[4] / paper5:.2f}; ratio to CV: this run "
          f"{ours[4] / cv5:.2f}, paper {paper5 / PAPER[0][1][4]:.2f}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
