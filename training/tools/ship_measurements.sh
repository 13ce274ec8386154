#!/usr/bin/env bash
# Ships a validation-selected candidate: keeps the previous shipped model's test results under a
# name of their own, reads the test parts once with the new weights, writes the shipped weights
# and their card, and measures what the docs report of every shipped model (docs/training.md,
# "How the shipped weights were made"): DDPM-200 and DDIM-20 test ratios, the rotated test,
# the bf16 and int8 denoiser checks of precision_test and int8_test (which stop the script if
# they fail), bf16 against fp32 over two noise seeds, the simulated test. The prose in docs/ is
# edited by hand from what it prints.
# usage: training/tools/ship_measurements.sh CANDIDATE.safetensors OLD_PREFIX
#   OLD_PREFIX names the results of the model shipped until now (e.g. nonoise54k), so that
#   docs/results/protocol/shipped_* can be rewritten without losing them.
# Environment: THREADS (2) for every evaluator run.
set -euo pipefail
cd "$(dirname "$0")/../.."
candidate=$1 old=$2
threads=${THREADS:-2}
shipped=model/weights/equidiff-us101.safetensors
protocol=docs/results/protocol
[ -f "$candidate" ] || { echo "no candidate weights at $candidate" >&2; exit 2; }
[ -e "$protocol/${old}_i80t-test_ddpm.json" ] && { echo "$protocol/${old}_* exists: pick another OLD_PREFIX" >&2; exit 2; }
step() { echo "== $(date +%H:%M:%S) $*"; }

step "keeping the previous shipped results as ${old}_*"
for f in "$protocol"/shipped_*; do
  git mv "$f" "$protocol/${old}_${f#"$protocol"/shipped_}" 2>/dev/null || mv "$f" "$protocol/${old}_${f#"$protocol"/shipped_}"
done

step "test parts, DDPM-200, DDIM-20 and every scene rotated"
THREADS=$threads bash scripts/evaluate_protocol.sh "$candidate" "$protocol/shipped" ddpm test
THREADS=$threads bash scripts/evaluate_protocol.sh "$candidate" "$protocol/shipped" ddim20 test
ROTATE=1 THREADS=$threads bash scripts/evaluate_protocol.sh "$candidate" "$protocol/shipped_rotated" ddpm test

step "shipped weights and card"
/usr/bin/python3 training/tools/finalize_weights.py "$candidate" \
  "$protocol/shipped_i80t-test_ddpm.json" "$protocol/shipped_us101t-test_ddpm.json" "$shipped"

step "bf16 denoiser against fp32 on the new weights (precision_test)"
# Weights-dependent: run 15's weights failed it on one input, so it gates the rest.
if ! ./build/tests/precision_test --gtest_filter='PrecisionTest.Bf16DenoiserOutputIsCloseToFp32OnTheShippedWeights'; then
  echo "the bf16 check fails on these weights: not shippable as they are" \
       "(undo: git checkout model/weights docs/results/protocol, then remove $protocol/${old}_*)" >&2
  exit 1
fi

step "int8 denoiser against fp32 on the new weights (int8_test)"
# The same gate for --precision int8 (docs/int8.md): the test suite checks it on the shipped weights.
if ! ./build/tests/int8_test --gtest_filter='Int8Test.DenoiserOutputIsCloseToFp32OnTheShippedWeights'; then
  echo "the int8 check fails on these weights: not shippable as they are" \
       "(undo: git checkout model/weights docs/results/protocol, then remove $protocol/${old}_*)" >&2
  exit 1
fi

step "bf16 against fp32, two noise seeds (docs/precision.md)"
mkdir -p build/precision
for set in us101t i80t; do for p in fp32 bf16; do for seed in 1 2; do
  ./build/eval/equidiff_eval --weights "$shipped" --data "build/datasets/$set-test.safetensors" \
    --max_scenes 1000 --samples 20 --sampler ddpm --threads "$threads" --seed "$seed" --precision "$p" \
    --json "build/precision/$set-$p-$seed.json" > /dev/null
done; done; done
/usr/bin/python3 - <<'PY'
import json
row = lambda e: e["equidiff"]["mean_of_samples"]["rmse"] + [e["equidiff"]["min_ade"], e["equidiff"]["min_fde"],
                                                           e["equidiff"]["nll"][0], e["equidiff"]["nll"][4]]
fmt = lambda v: " | ".join(f"{x:.3f}" for x in v)
dif = lambda a, b: " | ".join(f"{x - y:+.3f}" if abs(x - y) >= 0.0005 else "0.000" for x, y in zip(a, b))
for s, name in (("us101t", "US-101"), ("i80t", "I-80")):
    r = {(p, k): row(json.load(open(f"build/precision/{s}-{p}-{k}.json"))) for p in ("fp32", "bf16") for k in (1, 2)}
    print(f"| {name} (1000 scenes) | fp32, seed 1 | {fmt(r['fp32', 1])} |")
    print(f"| {name} (1000 scenes) | bf16, seed 1 | {fmt(r['bf16', 1])} |")
    for k in (1, 2):
        print(f"| {name} (1000 scenes) | **bf16 − fp32**, seed {k} | {dif(r['bf16', k], r['fp32', k])} |")
    print(f"| {name} (1000 scenes) | fp32 seed 2 − seed 1 (spread) | {dif(r['fp32', 2], r['fp32', 1])} |")
PY

step "simulated test (scripts/evaluate_sim.sh shipped)"
if [ -f build/datasets/sim-test.safetensors ]; then
  EVAL_THREADS=$threads bash scripts/evaluate_sim.sh shipped "$shipped"
else
  echo "build/datasets/sim-test.safetensors is missing (bash scripts/simulate.sh): simulated test skipped" >&2
fi

step "test ratios of the new shipped model"
for f in "$protocol"/shipped_*test_*.json.md; do echo "$f: $(grep -o 'interval.*' "$f" | head -1)"; done
step "done: edit docs/evaluation.md, docs/training.md, docs/precision.md, docs/results/sim_test.md and README.md from the above"
