#!/usr/bin/env bash
# Calibration report of the simulated data against the real US-101 subset: per simulation run
# (site x split) and for the simulated test set as a whole. Needs scripts/simulate.sh first.
# Writes docs/results/sim_calibration.{md,json} and docs/simulation-calibration.png.
# usage: scripts/calibrate.sh
set -euo pipefail
cd "$(dirname "$0")/.."
py=/usr/bin/python3
ngsim=$([ -f data/real/us101-trajectories-0750am-0805am-subset.txt ] && echo data/real || echo ../shared/data/ngsim)  # scripts/get-data.sh puts the files in data/real/
real=$ngsim/us101-trajectories-0750am-0805am-subset.txt
[ -f build/datasets/us101-train.safetensors ] || ./build/data/build_dataset --out build/datasets --name us101 "$real"
args=()
for run in us101-train us101-val us101-test i80-train i80-val i80-test; do
  split=${run#*-}
  ./build/data/build_dataset --out build/calibration --name "$run" --split "$split" --sample_stride 40 \
    "build/sim/$run/$run.txt" 2>/dev/null
  args+=(--sim "sim $run=build/sim/$run/$run.txt=build/calibration/$run-$split.safetensors")
done
$py data/sumo/calibrate.py --real "$real" --real_dataset build/datasets/us101-train.safetensors "${args[@]}" \
  --out_md docs/results/sim_calibration.md --out_json docs/results/sim_calibration.json --out_png_dir docs
