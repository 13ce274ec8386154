#!/usr/bin/env bash
# Issue 30's numbers (docs/calibration.md): coverage of the reply's 95 % ellipse and p50 / p90
# distances per horizon, NLL along / across and RMSE, on the protocol's real data (time split,
# docs/evaluation.md), DDPM-200 and DDIM-20, 20 samples, 1000 scenes evenly spread, 95 % intervals
# from resampling vehicles. Stages, in order:
#   val    the raw model on both validation parts (--calibration none) with --fit_dump
#   fit    scripts/fit_calibration.py on those dumps -> docs/results/calibration/calibration.json,
#          stored in the shipped weights' metadata (training/tools/set_calibration.py; tensors unchanged)
#   check  the calibrated model on the validation parts (what the fit promised, through the C++ path)
#   test   both test parts, raw and calibrated, once; the raw model with seed 2 for the seed spread
#   table  docs/results/calibration.md from the JSONs
# usage: scripts/calibration.sh [STAGE...]   (default: all, in order). An existing result is kept.
# Environment: BUILD (build): the build folder with eval/equidiff_eval and datasets/ (scripts/protocol_datasets.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
b=${BUILD:-build}
weights=model/weights/equidiff-us101.safetensors
res=docs/results/calibration
mkdir -p "$res" "$b/calibration"
stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=(val fit check test table)

run() {  # NAME SET PART SAMPLER CALIBRATION SEED [extra flags]
  local name=$1 set=$2 part=$3 sampler=$4 cal=$5 seed=$6; shift 6
  local out=$res/${name}_${set}-${part}_${sampler}.json f
  [ -f "$out" ] && return 0
  case $sampler in ddpm) f=(--sampler ddpm) ;; ddim*) f=(--sampler ddim --ddim_steps "${sampler#ddim}") ;; esac
  "./$b/eval/equidiff_eval" --weights "$weights" --data "$b/datasets/$set-$part.safetensors" --max_scenes 1000 \
    --samples 20 "${f[@]}" --threads 1 --seed "$seed" --calibration "$cal" --name "$name $set-$part" \
    --json "$out.tmp" "$@" > "${out%.json}.md" 2>/dev/null
  mv "$out.tmp" "$out"
  echo "$(date +%T) $out"
}

for stage in "${stages[@]}"; do
  case $stage in
    val)
      for s in ddpm ddim20; do for set in us101t i80t; do
        run raw "$set" val "$s" none 1 --fit_dump "$b/calibration/raw_${set}-val_${s}.dump.json"
      done; done ;;
    fit)
      /usr/bin/python3 scripts/fit_calibration.py "$res/calibration.json" \
        "fitted on us101t-val and i80t-val (time split), DDPM-200 and DDIM-20 pooled, 20 samples, 1000 scenes each (scripts/calibration.sh)" \
        "$b"/calibration/raw_{us101t,i80t}-val_{ddpm,ddim20}.dump.json | tee "$res/fit.log"
      # The diagnostic that chose the form: each horizon's two scales fitted on their own (not shipped).
      /usr/bin/python3 scripts/fit_calibration.py --free "$b/calibration/free.json" "per-horizon diagnostic" \
        "$b"/calibration/raw_{us101t,i80t}-val_{ddpm,ddim20}.dump.json > "$res/fit_per_horizon.log"
      /usr/bin/python3 training/tools/set_calibration.py "$weights" "$res/calibration.json" ;;
    check)
      for s in ddpm ddim20; do for set in us101t i80t; do run calibrated "$set" val "$s" weights 1; done; done ;;
    test)
      for s in ddpm ddim20; do for set in us101t i80t; do
        run raw "$set" test "$s" none 1
        run calibrated "$set" test "$s" weights 1
        run raw_seed2 "$set" test "$s" none 2
      done; done ;;
    table) /usr/bin/python3 scripts/calibration_table.py "$res" > docs/results/calibration.md && echo "wrote docs/results/calibration.md" ;;
    *) echo "unknown stage $stage" >&2; exit 2 ;;
  esac
done
