"""The full-NGSIM recipe end to end (--smoke: a tiny model, a few steps, two training processes)
on a small CSV in the official export layout made from the real subset: periods, datasets,
training, evaluation next to the paper's table, finalized weights, and the real server on a
loopback port answering a health check and a prediction, then exiting 0 on SIGTERM."""
import json
import math
import os
import subprocess

from conftest import REPO, build_dir, subset_path
from equidiff import safetensors_io
from export_csv import make_export_csv


def test_recipe_runs_end_to_end_on_a_small_export(tmp_path):
    csv = tmp_path / "export.csv"
    per_period = make_export_csv(subset_path(), csv)
    out = tmp_path / "recipe"
    r = subprocess.run(["bash", os.path.join(REPO, "scripts", "full_ngsim_recipe.sh"), "--smoke", "--nproc", "2",
                        "--build", build_dir(), "--out", str(out), str(csv)],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]

    periods = json.load(open(out / "periods" / "periods.json"))["periods"]
    assert [p["file"] for p in periods] == ["i-80-p1.csv", "us-101-p1.csv", "us-101-p2.csv"]   # no lankershim
    manifest = json.load(open(out / "datasets" / "ngsim-manifest.json"))
    assert [s["vehicles"] for s in manifest["sources"]] == [per_period] * 3
    for source in manifest["sources"]:   # the vehicle-id split is per period
        assert source["train"] > 0 and source["val"] > 0 and source["test"] > 0
    assert "0.7" in manifest["split_rule"]

    log = open(out / "run" / "train.log").read()
    assert "2 process(es)" in log and log.rstrip().endswith("done")
    ev = json.load(open(out / "eval" / "test.json"))
    rmse = ev["equidiff"]["mean_of_samples"]["rmse"]
    assert len(rmse) == 5 and all(math.isfinite(x) and x > 0 for x in rmse)
    assert ev["scenes"] == 20
    table = open(out / "eval" / "paper_comparison.md").read()
    assert "| EquiDiff (paper) | 0.55 | 1.21 | 1.92 | 3.03 | 4.01 |" in table
    assert f"mean of 5 (this run) | {rmse[0]:.2f} | {rmse[1]:.2f} |" in table

    _, meta = safetensors_io.load(str(out / "equidiff-ngsim.safetensors"))
    summary = json.loads(meta["evaluation_summary"])
    assert summary["data"] == "ngsim-test.safetensors" and summary["scenes"] == 20
    assert os.path.exists(out / "equidiff-ngsim.json")
    assert open(out / "health.txt").read().strip() == "SERVING"
    assert os.path.getsize(out / "predict.txt") > 0
    assert "answered and exited 0 on SIGTERM" in r.stdout
