"""How the sampler trades the mean's accuracy against calibration, on validation data only.

Fewer DDIM steps pull the samples towards their mean: the mean of 20 gets a little closer to the truth while
the spread shrinks below what the errors need, so the NLL rises and more truths fall outside the samples'
range. This table puts both sides of that trade next to each other for one weights file
(scripts/sampler_sweep.sh writes the evaluator JSON it reads).

usage: sampler_table.py PREFIX SAMPLER...   reads PREFIX_<set>-val_<sampler>.json for set in us101t, i80t
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tools import select_model                         # noqa: E402

NAMES = {"us101t": "US-101", "i80t": "I-80"}   # the selection rule's validation sets, as the table names them
CALIBRATED_OUTSIDE = 2 / 21   # the chance that a truth falls outside 20 exchangeable samples' range


def load(prefix, sampler):
    """Both validation results of one weights file and sampler, as the selection rule reads them."""
    return select_model.load_validation(os.path.dirname(prefix), os.path.basename(prefix), sampler)


def row(results):
    cells = [results[select_model.SETS[0]]["sampler"], f"{select_model.score(results):.3f}"]
    for key in select_model.SETS:
        ev = results[key]
        ratio = ev["protocol"]["rmse_ratio_to_cv"]
        cal = ev["protocol"]["calibration"]
        cells += [f"{ratio[0][0]:.3f}", f"{ratio[4][0]:.3f}", f"{ev['equidiff']['min_fde']:.2f}",
                  f"{cal['nll_along']['mean'][4]:.2f}", f"{cal['outside_range_along'][4]:.2f}"]
    return "| " + " | ".join(cells) + " |"


def table(prefix, samplers):
    head = ["sampler", "val score"]
    for name in (NAMES[k] for k in select_model.SETS):
        head += [f"{name} 1 s", f"{name} 5 s", f"{name} minFDE_20 m", f"{name} NLL along 5 s",
                 f"{name} outside range along 5 s"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    lines += [row(load(prefix, s)) for s in samplers]
    return lines + ["", f"Ratios: RMSE of the mean of 20 over CV's. Outside range: the share of truths beyond the "
                        f"20 samples' range along the heading ({CALIBRATED_OUTSIDE:.3f} if calibrated)."]


if __name__ == "__main__":
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    print("\n".join(table(sys.argv[1], sys.argv[2:])))
