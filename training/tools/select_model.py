"""Chooses the weights to ship from the evaluator's validation results (docs/evaluation.md, "The selection rule").

Each candidate is scored by its mean validation ratio to constant velocity (RMSE of the mean of 20 / RMSE of
CV, averaged over 1..5 s and both real files; lower is better). A candidate may replace the reference (the
shipped weights) only if its samples are not worse calibrated where the data measure the motion: the mean
1-D NLL along the heading on both files, and across it on US-101, may rise by at most TOLERANCE nats at any
horizon. I-80's cross-track NLL is reported, not guarded: its lateral positions are smoothed lane centres.
Test results are never read.

usage: select_model.py --reference RUN [--tolerance 0.1] [--results DIR] [--sampler ddim20] CANDIDATE...
Reads DIR/<run>_<set>-val_<sampler>.json for set in us101t, i80t; prints a markdown table and the choice.
"""
import argparse
import json
import os
import sys

SETS = ("us101t", "i80t")
# (set, calibration key) pairs the guard compares; the rest are shown only.
GUARDED = (("us101t", "nll_along"), ("i80t", "nll_along"), ("us101t", "nll_cross"))
SHOWN = GUARDED + (("i80t", "nll_cross"),)


def load_validation(results, run, sampler):
    out = {}
    for s in SETS:
        path = os.path.join(results, f"{run}_{s}-val_{sampler}.json")
        with open(path) as f:
            ev = json.load(f)
        if "calibration" not in ev["protocol"]:
            raise SystemExit(f"{path} has no calibration block: re-run the evaluator on it")
        out[s] = ev
    return out


def score(ev):
    """Mean over both files and five horizons of the ratio of RMSEs to CV."""
    return sum(sum(r[0] for r in ev[s]["protocol"]["rmse_ratio_to_cv"]) / 5 for s in SETS) / len(SETS)


def nll(ev, s, key):
    return ev[s]["protocol"]["calibration"][key]["mean"]


def calibration_rise(candidate, reference):
    """Largest increase of a guarded mean NLL over the reference, over horizons and guarded pairs."""
    return max(c - r for s, key in GUARDED for c, r in zip(nll(candidate, s, key), nll(reference, s, key)))


def choose(evals, reference, tolerance):
    """The run with the lowest score among the reference and the candidates that pass the guard."""
    best = reference
    for run, ev in evals.items():
        if run != reference and calibration_rise(ev, evals[reference]) <= tolerance and score(ev) < score(evals[best]):
            best = run
    return best


def table(evals, reference, tolerance):
    head = "| run | mean val ratio | " + " | ".join(f"{s} {k[4:]} NLL 1 s / 5 s" for s, k in SHOWN) + \
           " | largest guarded rise | passes |"
    lines = [head, "|" + " --- |" * (len(SHOWN) + 4)]
    for run, ev in evals.items():
        rise = calibration_rise(ev, evals[reference])
        ok = "reference" if run == reference else ("yes" if rise <= tolerance else "no")
        cells = " | ".join(f"{nll(ev, s, k)[0]:.2f} / {nll(ev, s, k)[4]:.2f}" for s, k in SHOWN)
        lines.append(f"| {run} | {score(ev):.3f} | {cells} | {rise:+.3f} | {ok} |")
    return lines


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--reference", required=True, help="the shipped run")
    p.add_argument("--tolerance", type=float, default=0.1, help="allowed rise of a guarded mean NLL (nats)")
    p.add_argument("--results", default="docs/results/protocol")
    p.add_argument("--sampler", default="ddim20")
    p.add_argument("candidates", nargs="+")
    a = p.parse_args(argv)
    runs = [a.reference] + [c for c in a.candidates if c != a.reference]
    evals = {run: load_validation(a.results, run, a.sampler) for run in runs}
    print("\n".join(table(evals, a.reference, a.tolerance)))
    print(f"\nchoice: {choose(evals, a.reference, a.tolerance)} (tolerance {a.tolerance} nats)")


if __name__ == "__main__":
    main(sys.argv[1:])
