"""Markdown table: an equidiff_eval JSON on NGSIM next to the paper's table (RMSE in m at 1..5 s).
usage: paper_comparison.py EVAL.json > TABLE.md

The paper's numbers (EquiDiff, ITSC 2023, "Comparison of RMSE for 5s Trajectory Prediction", on
NGSIM US-101 + I-80, CS-LSTM's protocol); docs/training-at-scale.md says how to compare with them.
"""
import json
import os
import sys

PAPER = [("CV (paper)", [0.73, 1.78, 3.13, 4.78, 6.68]),
         ("CS-LSTM (paper)", [0.61, 1.27, 2.09, 3.10, 4.37]),
         ("EquiDiff (paper)", [0.55, 1.21, 1.92, 3.03, 4.01])]


def row(name, values):
    return f"| {name} | " + " | ".join(f"{v:.2f}" for v in values) + " |"


def main(path):
    with open(path) as f:
        ev = json.load(f)
    n = ev["samples_per_scene"]
    ours = [(f"CV, last 0.2 s displacement (these scenes)", ev["cv_last_displacement"]["rmse"]),
            (f"EquiDiff {ev['sampler']}, one sample (this run)", ev["equidiff"]["one_sample"]["rmse"]),
            (f"EquiDiff {ev['sampler']}, mean of {n} (this run)", ev["equidiff"]["mean_of_samples"]["rmse"])]
    print(f"{os.path.basename(ev['data'])}, {ev['scenes']} scenes, {n} samples each; weights "
          f"{os.path.basename(ev['weights'])}\n")
    print("| method | RMSE 1 s | 2 s | 3 s | 4 s | 5 s |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, values in PAPER + ours:
        print(row(name, values))
    mean5, paper5 = ev["equidiff"]["mean_of_samples"]["rmse"][4], PAPER[2][1][4]
    cv5 = ev["cv_last_displacement"]["rmse"][4]
    print(f"\n5 s: this run / paper EquiDiff = {mean5 / paper5:.2f}; ratio to CV: this run "
          f"{mean5 / cv5:.2f}, paper {paper5 / PAPER[0][1][4]:.2f}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
