#!/usr/bin/python3
"""Reliability plot of the reply's statistics per horizon (docs/calibration.md): the nominal level
(p50 0.50, p90 0.90, ellipse 0.95) against the share of real positions inside, raw and calibrated,
on the test parts, with the 95 % vehicle-bootstrap intervals. Reads scripts/calibration.sh's JSONs.
usage: plot_coverage.py RESULTS_DIR OUT.png"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

LEVELS = [("p50", 0.50), ("p90", 0.90), ("ellipse95", 0.95)]
RUNS = [("us101t", "ddpm", "US-101 DDPM-200", "o"), ("us101t", "ddim20", "US-101 DDIM-20", "s"),
        ("i80t", "ddpm", "I-80 DDPM-200", "^"), ("i80t", "ddim20", "I-80 DDIM-20", "v")]


def main(d, out):
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.8), sharey=True)
    for h, ax in enumerate(axes):
        ax.plot([0.4, 1.0], [0.4, 1.0], color="0.6", lw=0.8)
        ax.axhspan(0.92, 0.98, xmin=(0.95 - 0.4) / 0.6 - 0.02, xmax=(0.95 - 0.4) / 0.6 + 0.02, color="g", alpha=0.15)
        ax.axhspan(0.87, 0.93, xmin=(0.90 - 0.4) / 0.6 - 0.02, xmax=(0.90 - 0.4) / 0.6 + 0.02, color="g", alpha=0.15)
        for k, (s, sampler, label, marker) in enumerate(RUNS):
            for name, colour in (("raw", "0.55"), ("calibrated", "C%d" % k)):
                p = os.path.join(d, f"{name}_{s}-test_{sampler}.json")
                if not os.path.exists(p):
                    continue
                cov = json.load(open(p))["protocol"]["coverage"]
                xs = [lvl + (k - 1.5) * 0.006 + (0.003 if name == "calibrated" else -0.003) for _, lvl in LEVELS]
                ys = [cov[key][h][0] for key, _ in LEVELS]
                err = [[cov[key][h][0] - cov[key][h][1] for key, _ in LEVELS], [cov[key][h][2] - cov[key][h][0] for key, _ in LEVELS]]
                ax.errorbar(xs, ys, yerr=err, fmt=marker, color=colour, ms=4, lw=0.8, capsize=1.5,
                            label=f"{label}, {name}" if h == 0 else None, mfc="none" if name == "raw" else colour)
        ax.set_xlim(0.4, 1.0)
        ax.set_ylim(0.25, 1.0)
        ax.set_title(f"{h + 1} s")
        ax.set_xlabel("nominal (p50, p90, ellipse 95 %)")
    axes[0].set_ylabel("share of real positions inside (test)")
    fig.legend(loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
