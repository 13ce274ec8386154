"""The sampler table (tools/sampler_table.py): each row reads the right horizon, set and calibration field of
the evaluator's JSON, and its score is the selection rule's (tools/select_model.score)."""
import json

from tools import sampler_table


def fake_result(sampler, base, nll, outside):
    ratios = [[base + 0.01 * h, base, base + 0.02 * h] for h in range(5)]
    return {"sampler": sampler, "equidiff": {"min_fde": 1.25},
            "protocol": {"rmse_ratio_to_cv": ratios,
                         "calibration": {"nll_along": {"mean": [0, 0, 0, 0, nll]},
                                         "outside_range_along": [0, 0, 0, 0, outside]}}}


def write(tmp_path, sampler, per_set):
    for key, result in per_set.items():
        with open(tmp_path / f"w_{key}-val_{sampler}.json", "w") as f:
            json.dump(result, f)


def test_rows_read_the_first_and_last_horizon_of_each_set(tmp_path):
    write(tmp_path, "ddim5", {"us101t": fake_result("ddim-5", 0.9, 3.5, 0.25),
                              "i80t": fake_result("ddim-5", 0.6, 3.0, 0.125)})
    lines = sampler_table.table(str(tmp_path / "w"), ["ddim5"])
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert cells == ["ddim-5", "0.770", "0.900", "0.940", "1.25", "3.50", "0.25",
                     "0.600", "0.640", "1.25", "3.00", "0.12"]
    assert len(lines[0].split("|")) == len(lines[2].split("|"))
