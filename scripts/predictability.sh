#!/usr/bin/env bash
# How much of the future the inputs can explain: deterministic regressors (ridge, MLP; own
# history, then + neighbours) trained on each train split and scored on the evaluator's test
# scenes (training/tools/predictability_probe.py) -> docs/results/predictability.{md,json}.
# Sets: us101 and sim (split by vehicle id), us101t and i80t (the time-split protocol's train/val/test
# parts, scripts/protocol_datasets.sh): the yardsticks of the out-of-period targets.
# usage: scripts/predictability.sh [SET ...]   (default: all four; the page lists every set with results)
# A yardstick for the RMSE targets: EquiDiff's mean of 20 samples estimates the same conditional
# mean that these regressors fit directly. About a minute per data set on one core.
set -euo pipefail
cd "$(dirname "$0")/.."
py=/usr/bin/python3
out=docs/results
sets=("$@"); [ ${#sets[@]} -gt 0 ] || sets=(us101 sim us101t i80t)
for set in "${sets[@]}"; do
  d=build/datasets/$set
  for s in train val test; do
    [ -f "$d-$s.safetensors" ] || { echo "$d-$s.safetensors is missing (scripts/simulate.sh, build_dataset)" >&2; exit 1; }
  done
  echo "== $set" >&2
  $py training/tools/predictability_probe.py --train "$d-train.safetensors" --val "$d-val.safetensors" \
    --test "$d-test.safetensors" --scenes 1000 --json "$out/predictability_$set.json" >/dev/null
done
$py - "$out" <<'PY'
import json, sys
out = sys.argv[1]
names = {"cv_last": "CV, last 0.2 s displacement", "cv_mean_1s": "CV, mean velocity over 1 s",
         "ridge_own": "ridge, own history", "mlp_own": "MLP, own history",
         "mlp_own_nbrs": "MLP, own history + 6 nearest neighbours",
         "mlp_own_nbrs_on_train": "the same MLP scored on train scenes"}
lines = []
import os
titles = (("us101", "Real US-101 subset, split by vehicle id"), ("sim", "Simulated"),
          ("us101t", "Real US-101 subset, time split (test: the last 4.5 minutes, after a 30 s gap)"),
          ("i80t", "Real I-80, every vehicle, time split (test: the last 3 minutes, after a 30 s gap)"))
for set, title in titles:
    if not os.path.exists(f"{out}/predictability_{set}.json"):
        continue
    r = json.load(open(f"{out}/predictability_{set}.json"))
    lines += [f"{title}: trained on {r['train']} ({r['train_samples']} samples), early-stopped on the val split, "
              f"{r['scenes']} test scenes (the evaluator's). RMSE in metres.", "",
              "| predictor | 1 s | 2 s | 3 s | 4 s | 5 s |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {names[k]} | " + " | ".join(f"{x:.2f}" for x in v) + " |" for k, v in r["rmse_1_to_5s"].items()]
    lines.append("")
open(f"{out}/predictability.md", "w").write("\n".join(lines))
print("\n".join(lines))
PY
