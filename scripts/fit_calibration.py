#!/usr/bin/python3
"""Fits the spread calibration (docs/calibration.md) on validation dumps of equidiff_eval --fit_dump
(--calibration none): scales of the samples' deviations from their mean along the heading (linear
in the horizon, 1..5 s) and across it (one for all horizons), chosen on a grid (steps of 0.0125)
to bring the 95 % predictive ellipse to 0.95 and the
predictive p90 / p50 distances to 0.90 / 0.50 coverage (squared misses, p50 weighted 1/4), each
validation dump weighted equally (pass both files' dumps of both samplers for one calibration of all).
Reproduces the C++ statistics (model/src/stats.cc) exactly. Prints the coverage before and after.
--free fits each horizon's two scales on their own instead (the diagnostic that chose the form).
usage: fit_calibration.py [--free] OUT.json NOTE DUMP.json [DUMP.json ...]"""
import json
import sys

import numpy as np

TARGETS = {"ellipse95": 0.95, "p90": 0.90, "p50": 0.50}
WEIGHTS = {"ellipse95": 1.0, "p90": 1.0, "p50": 0.25}  # the ellipse and p90 have targets (issue 30); p50 less


def ellipse_scale2(n, coverage=0.95):
    m = n - 2
    return 2 * (n - 1) * (n + 1) / (n * (n - 2)) * (m / 2 * ((1 - coverage) ** (-2 / m) - 1))


def predictive_percentile(d, q):
    """d: (S, n) distances; stats.cc's PredictivePercentile per row."""
    n = d.shape[1]
    d = np.sort(d, axis=1)
    pos = min(max(q * (n + 1) - 1, 0.0), n - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, n - 1)
    return (d[:, lo] + (pos - lo) * (d[:, hi] - d[:, lo])) * np.sqrt((n + 1) / (n - 1))


def load(path, h):
    scenes = json.load(open(path))
    a = np.array([s["along"][h] for s in scenes])
    c = np.array([s["across"][h] for s in scenes])
    y = np.array([s["truth"][h] for s in scenes])
    return a, c, y


def coverage(a, c, y, sa, sc):
    """Coverage of the ellipse, p90 and p50 for the samples scaled by (sa, sc)."""
    A, C = sa * a, sc * c
    n = A.shape[1]
    A = A - A.mean(1, keepdims=True)
    C = C - C.mean(1, keepdims=True)
    vaa, vcc, vac = (A * A).sum(1) / (n - 1), (C * C).sum(1) / (n - 1), (A * C).sum(1) / (n - 1)
    det = vaa * vcc - vac * vac
    ra, rc = y[:, 0], y[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        m2 = np.where(det > 0, (vcc * ra * ra - 2 * vac * ra * rc + vaa * rc * rc) / det, np.inf)
    d = np.hypot(A, C)
    dy = np.hypot(ra, rc)
    return {"ellipse95": float(np.mean(m2 <= ellipse_scale2(n))),
            "p90": float(np.mean(dy <= predictive_percentile(d, 0.90))),
            "p50": float(np.mean(dy <= predictive_percentile(d, 0.50)))}


def main(out, note, dumps, free=False):
    # Per horizon, the loss on a grid of (along, across) scales; then the calibration with the
    # along scale linear in the horizon and one across scale (per-horizon fits scatter without a
    # trend across the road and rise along it: docs/calibration.md), minimising the summed loss.
    grid = np.round(np.arange(0.9, 1.6001, 0.0125), 4)
    data = [[load(p, h) for p in dumps] for h in range(5)]
    loss = np.zeros((5, len(grid), len(grid)))
    for h in range(5):
        for i, sa in enumerate(grid):
            for j, sc in enumerate(grid):
                covs = [coverage(a, c, y, sa, sc) for a, c, y in data[h]]
                loss[h, i, j] = sum(WEIGHTS[k] * (cv[k] - t) ** 2 for cv in covs for k, t in TARGETS.items())
    if free:  # each horizon on its own
        picks = [np.unravel_index(np.argmin(loss[h]), loss[h].shape) for h in range(5)]
        cal = {"horizons_s": [1.0, 2.0, 3.0, 4.0, 5.0], "along": [float(grid[i]) for i, _ in picks],
               "across": [float(grid[j]) for _, j in picks], "note": note}
        return report_and_write(out, cal, dumps, data)
    best = None
    for i1 in range(len(grid)):
        for i5 in range(len(grid)):
            idx = [int(round(i1 + (i5 - i1) * h / 4)) for h in range(5)]
            total = loss[np.arange(5), idx, :].sum(0)  # per across index
            j = int(np.argmin(total))
            if best is None or total[j] < best[0]:
                best = (total[j], idx, j)
    _, idx, j = best
    cal = {"horizons_s": [1.0, 2.0, 3.0, 4.0, 5.0], "along": [float(grid[i]) for i in idx],
           "across": [float(grid[j])] * 5, "note": note}
    report_and_write(out, cal, dumps, data)


def report_and_write(out, cal, dumps, data):
    report = []
    for h in range(5):
        for p, (a, c, y) in zip(dumps, data[h]):
            r, cv = coverage(a, c, y, 1.0, 1.0), coverage(a, c, y, cal["along"][h], cal["across"][h])
            report.append(f"{h + 1} s  {p}: raw " + " ".join(f"{k} {r[k]:.3f}" for k in TARGETS) +
                          f"  ->  along {cal['along'][h]:.4f} across {cal['across'][h]:.4f}: " +
                          " ".join(f"{k} {cv[k]:.3f}" for k in TARGETS))
    print("\n".join(report))
    with open(out, "w") as f:
        json.dump(cal, f, indent=1)
    print(f"wrote {out}: {json.dumps(cal)}")


if __name__ == "__main__":
    args = sys.argv[1:]
    free = bool(args) and args[0] == "--free"
    args = args[1:] if free else args
    if len(args) < 3:
        sys.exit(__doc__)
    main(args[0], args[1], args[2:], free)
