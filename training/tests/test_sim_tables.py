"""The simulated test's tables (tools/sim_tables.py): the shipped model's rows in
docs/results/sim_test.md are the ones its evaluation JSON gives, so a shipped model cannot leave
the page stale."""
import json
import os

from tools import sim_tables

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "results")


def load(name):
    with open(os.path.join(RESULTS, name + ".json")) as f:
        return json.load(f)


def test_the_shipped_rows_on_the_results_page_match_the_json():
    rows = [r for r in sim_tables.shipped_section(load) if r.startswith(("| EquiDiff (shipped)", "| CV"))]
    assert len(rows) == 6
    with open(os.path.join(RESULTS, "sim_test.md")) as f:
        page = f.read().splitlines()
    for row in rows:
        assert row in page, row


def test_rows_format_both_evaluators_json():
    metrics = {"one_sample": {"rmse": [1, 2, 3, 4, 5]}, "mean_of_samples": {"rmse": [0.5, 1, 1.5, 2, 2.5]},
               "min_ade": 0.25, "min_fde": 0.75, "miss_rate": 0.125, "nll": [0, 0, 0, 0, 3.5]}
    cpp, pytorch = sim_tables.rows("m", {"equidiff": metrics}), sim_tables.rows("m", metrics)
    assert cpp == pytorch
    assert cpp[1] == "| m, mean of 20 | 0.50 | 1.00 | 1.50 | 2.00 | 2.50 | 0.25 | 0.75 | 0.125 | 3.50 |"
