#!/usr/bin/python3
"""docs/results/calibration.md from scripts/calibration.sh's JSONs (equidiff_eval --json).
usage: calibration_table.py RESULTS_DIR"""
import json
import os
import sys

SETS = [("us101t", "US-101"), ("i80t", "I-80")]
SAMPLERS = [("ddpm", "DDPM-200"), ("ddim20", "DDIM-20")]


def load(d, name, s, part, sampler):
    p = os.path.join(d, f"{name}_{s}-{part}_{sampler}.json")
    return json.load(open(p)) if os.path.exists(p) else None


def cells(rows):
    return " | ".join(f"{v:.3f} [{lo:.3f}, {hi:.3f}]" for v, lo, hi in rows)


def main(d):
    out = ["# Coverage of the reply's statistics (issue 30)", "",
           "Written by `scripts/calibration.sh table` from the JSONs in `docs/results/calibration/` (equidiff_eval "
           "--json; the commands are in scripts/calibration.sh and docs/calibration.md). Shipped weights, 20 "
           "samples, up to 1000 scenes evenly spread, seed 1; [95 % interval] from 2000 resamples of vehicles. "
           "`raw`: the model's samples (--calibration none); `calibrated`: the weights' calibration applied, as "
           "the server does by default. Ellipse: the 95 % predictive ellipse (target 0.92-0.98); p90 / p50: "
           "the predictive distances (targets 0.87-0.93 / about 0.50).", ""]
    cal_path = os.path.join(d, "calibration.json")
    if os.path.exists(cal_path):
        cal = json.load(open(cal_path))
        out += ["Calibration (scales of the samples' deviations from their mean at 1 / 2 / 3 / 4 / 5 s):", "",
                "- along the heading: " + " / ".join(f"{x:.3f}" for x in cal["along"]),
                "- across the heading: " + " / ".join(f"{x:.3f}" for x in cal["across"]), ""]
    for part, title in (("test", "Test parts (read once, after the calibration was chosen on validation)"),
                        ("val", "Validation parts (the calibration was fitted here)")):
        out += [f"## {title}", ""]
        for s, sname in SETS:
            for sampler, pname in SAMPLERS:
                runs = [(n, load(d, n, s, part, sampler)) for n in ("raw", "calibrated")]
                runs = [(n, r) for n, r in runs if r]
                if not runs:
                    continue
                r0 = runs[0][1]
                out += [f"### {sname} {part}, {pname} ({r0['scenes']} scenes, {r0['protocol']['vehicles']} vehicles)", "",
                        "| samples | statistic | 1 s | 2 s | 3 s | 4 s | 5 s |", "| --- | --- | --- | --- | --- | --- | --- |"]
                for n, r in runs:
                    c = r["protocol"]["coverage"]
                    for k, label in (("ellipse95", "95 % ellipse"), ("p90", "within p90"), ("p50", "within p50"),
                                     ("nll_along", "NLL along (mean)"), ("nll_cross", "NLL across (mean)")):
                        out.append(f"| {n} | {label} | {cells(c[k])} |")
                out.append("")
                rm = [(n, r["equidiff"]["mean_of_samples"]["rmse"][4], r["equidiff"]["one_sample"]["rmse"][4]) for n, r in runs]
                seed2 = load(d, "raw_seed2", s, part, sampler)
                line = "5 s RMSE, mean of 20 / one sample: " + "; ".join(f"{n} {a:.3f} / {o:.3f} m" for n, a, o in rm)
                if seed2:
                    line += (f"; raw with seed 2: {seed2['equidiff']['mean_of_samples']['rmse'][4]:.3f} / "
                             f"{seed2['equidiff']['one_sample']['rmse'][4]:.3f} m")
                out += [line + ".", ""]
    print("\n".join(out))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
