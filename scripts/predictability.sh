#!/usr/bin/env bash
# How much of the future the inputs can explain: deterministic regressors (ridge, MLP; own
# history, then + neighbours) trained on each train split and scored on the evaluator's test
# scenes (training/tools/predictability_probe.py) -> docs/results/predictability.{md,json}.
# Sets: us101 and sim (split by vehicle id), us101t and i80t (the time-split protocol's train/val/test
# parts, scripts/protocol_datasets.sh): the yardsticks of the out-of-period targets.
# Set "sites": ridge only, fitted on one real site's train part or on both pooled (as the trainer
# mixes them) and scored on each site's test part: is a linear fit of one site's histories right
# for the other?
# usage: scripts/predictability.sh [SET ...]   (default: all four and sites; the page lists every set with results)
# A yardstick for the RMSE targets: EquiDiff's mean of 20 samples estimates the same conditional
# mean that these regressors fit directly. About a minute per data set on one core.
set -euo pipefail
cd "$(dirname "$0")/.."
py=/usr/bin/python3
out=docs/results
sets=("$@"); [ ${#sets[@]} -gt 0 ] || sets=(us101 sim us101t i80t sites)
sites() {   # ridge fitted on each real site, and on both, scored on each test part
  local d=build/datasets
  for test in us101t i80t; do
    for fit in us101t i80t both; do
      local train=("$d/$fit-train.safetensors") val=("$d/$fit-val.safetensors")
      [ "$fit" = both ] && train=("$d/us101t-train.safetensors" "$d/i80t-train.safetensors") \
                        && val=("$d/us101t-val.safetensors" "$d/i80t-val.safetensors")
      $py training/tools/predictability_probe.py --train "${train[@]}" --val "${val[@]}" --ridge_only \
        --test "$d/$test-test.safetensors" --scenes 1000 --json "$out/predictability_sites_${fit}_$test.json" >/dev/null
    done
  done
}
for set in "${sets[@]}"; do
  if [ "$set" = sites ]; then echo "== sites" >&2; sites; continue; fi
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
fits = (("us101t", "US-101 train part"), ("i80t", "I-80 train part"), ("both", "both, pooled"))
if all(os.path.exists(f"{out}/predictability_sites_{f}_{t}.json") for f, _ in fits for t in ("us101t", "i80t")):
    lines += ["Which site a linear fit learns from: ridge on the target's own history (penalty chosen on the "
              "fit's val parts), RMSE at 1 s / 5 s in metres on each time-split test part (1000 scenes).", "",
              "| test part | CV | " + " | ".join(f"ridge fitted on {n}" for _, n in fits) + " |",
              "| --- | --- | --- | --- | --- |"]
    for t, name in (("us101t", "US-101"), ("i80t", "I-80")):
        r = {f: json.load(open(f"{out}/predictability_sites_{f}_{t}.json"))["rmse_1_to_5s"] for f, _ in fits}
        cell = lambda v: f"{v[0]:.2f} / {v[4]:.2f}"
        lines.append(f"| {name} | {cell(r['both']['cv_last'])} | " + " | ".join(cell(r[f]["ridge_own"]) for f, _ in fits) + " |")
    lines.append("")
open(f"{out}/predictability.md", "w").write("\n".join(lines))
print("\n".join(lines))
PY
