"""The full-NGSIM recipe end to end (--smoke: a tiny model, a few steps, two training processes)
on a small CSV in the official export layout made from the real subset: periods, one dataset
build per period, training on the pooled periods, evaluation per period pooled next to the paper's
table, finalized weights, and the real server on a loopback port answering a health check and a
prediction, then exiting 0 on SIGTERM."""
import json
import math
import os
import subprocess

from conftest import REPO, build_dir, subset_path
from equidiff import safetensors_io
from export_csv import make_export_csv

PERIODS = ["i-80-p1", "us-101-p1", "us-101-p2"]   # the export's lankershim rows are left out


def test_recipe_runs_end_to_end_on_a_small_export(tmp_path):
    csv = tmp_path / "export.csv"
    per_period = make_export_csv(subset_path(), csv)
    out = tmp_path / "recipe"
    r = subprocess.run(["bash", os.path.join(REPO, "scripts", "full_ngsim_recipe.sh"), "--smoke", "--nproc", "2",
                        "--build", build_dir(), "--out", str(out), str(csv)],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]

    periods = json.load(open(out / "periods" / "periods.json"))["periods"]
    assert [p["file"] for p in periods] == [p + ".csv" for p in PERIODS]
    counts = {}
    for name in PERIODS:   # one build per period: the vehicle-id split is per period
        manifest = json.load(open(out / "datasets" / f"{name}-manifest.json"))
        (source,) = manifest["sources"]
        assert source["vehicles"] == per_period and "0.7" in manifest["split_rule"]
        assert source["train"] > 0 and source["val"] > 0 and source["test"] > 0
        counts[name] = source

    conf = json.load(open(out / "train_config.json"))
    assert [[os.path.basename(p) for p in conf["train"][0]]] == [[p + "-train.safetensors" for p in PERIODS]]
    log = open(out / "run" / "train.log").read()
    assert f"train samples [{sum(c['train'] for c in counts.values())}]" in log   # the periods pooled
    assert "2 process(es)" in log and log.rstrip().endswith("done")

    evals = {name: json.load(open(out / "eval" / f"{name}.json")) for name in PERIODS}
    for ev in evals.values():
        rmse = ev["equidiff"]["mean_of_samples"]["rmse"]
        assert ev["scenes"] == 20 and len(rmse) == 5 and all(math.isfinite(x) and x > 0 for x in rmse)
    # The pooled 1 s RMSE weighs each period's mean squared error by its test samples.
    w = {name: counts[name]["test"] for name in PERIODS}
    pooled_1s = math.sqrt(sum(w[n] * evals[n]["equidiff"]["mean_of_samples"]["rmse"][0] ** 2 for n in PERIODS)
                          / sum(w.values()))
    table = open(out / "eval" / "paper_comparison.md").read()
    assert "| EquiDiff (paper) | 0.55 | 1.21 | 1.92 | 3.03 | 4.01 |" in table
    assert "| CS-LSTM (paper) | 0.61 | 1.27 | 2.09 | 3.10 | 4.37 |" in table
    assert f"mean of 5 (this run, pooled) | {pooled_1s:.2f} |" in table

    _, meta = safetensors_io.load(str(out / "equidiff-ngsim.safetensors"))
    summaries = json.loads(meta["evaluation_summary"])
    assert sorted(s["data"] for s in summaries) == [p + "-test.safetensors" for p in PERIODS]
    assert os.path.exists(out / "equidiff-ngsim.json")
    assert open(out / "health.txt").read().strip() == "SERVING"
    assert "target" in open(out / "predict.txt").read()
    assert "answered and exited 0 on SIGTERM" in r.stdout
