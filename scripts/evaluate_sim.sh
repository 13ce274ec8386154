#!/usr/bin/env bash
# The simulated test set's tables (docs/results/sim_test*, see docs/evaluation.md): the shipped weights
# with the C++ evaluator (DDPM-200, the rotated test), and the ablation runs EquiDiff /
# EquiDiff-Ctx / EquiDiff-Eq, and EquiDiff with the paper's GAT (training/configs/sim_c64_*.json). EquiDiff-Eq runs in the PyTorch
# evaluator (the C++ engine implements the equivariant variants only), so the ablation rows all
# use the same scenes and the same noise streams (seed + scene, sample) in both evaluators.
# usage: scripts/evaluate_sim.sh [all|shipped|ablations|tables] [shipped-weights] [scenes] [ablation-scenes]
# (shipped / ablations: run only that part's evaluations; tables: none; the tables are then
# written from the JSON that exists)
set -euo pipefail
cd "$(dirname "$0")/.."
part=${1:-all}
weights=${2:-model/weights/equidiff-us101.safetensors}
scenes=${3:-1000}
ab_scenes=${4:-300}
py=/usr/bin/python3
out=docs/results
data=build/datasets/sim-test.safetensors
[ -f "$data" ] || { echo "$data is missing: run scripts/simulate.sh" >&2; exit 1; }
cmake --build build -j"$(nproc)" --target equidiff_eval_tool >/dev/null
E="./build/eval/equidiff_eval --data $data --threads ${EVAL_THREADS:-$(nproc)}"
if [ "$part" = all ] || [ "$part" = shipped ]; then
$E --weights "$weights" --max_scenes "$scenes" --json $out/sim_test_ddpm.json
$E --weights "$weights" --max_scenes "$scenes" --rotate --json $out/sim_test_ddpm_rotated.json
fi
if [ "$part" = all ] || [ "$part" = ablations ]; then
for v in equidiff equidiff-paper-gat equidiff-ctx; do
  $E --weights "build/runs/sim_c64_$v/ema.safetensors" --max_scenes "$ab_scenes" --json "$out/sim_ablation_$v.json"
done
$E --weights build/runs/sim_c64_equidiff/ema.safetensors --max_scenes "$ab_scenes" --rotate --json "$out/sim_ablation_equidiff_rotated.json"
# The C++-evaluable rows once more on the shipped model's 1000 scenes: is the ordering robust?
for v in equidiff equidiff-paper-gat equidiff-ctx; do
  $E --weights "build/runs/sim_c64_$v/ema.safetensors" --max_scenes "$scenes" --json "$out/sim_ablation_${v}_${scenes}.json"
done
for r in "" "--rotate"; do
  $py training/evaluate.py --weights build/runs/sim_c64_equidiff-eq/ema.safetensors --data "$data" \
    --max_scenes "$ab_scenes" $r --json "$out/sim_ablation_equidiff-eq${r:+_rotated}.json" >/dev/null
done
# The two evaluators on the same weights, scenes and noise (the ablation EquiDiff, 40 scenes).
$E --weights build/runs/sim_c64_equidiff/ema.safetensors --max_scenes 40 --sampler ddim --ddim_steps 10 \
  --json build/cross_check_cpp.json >/dev/null
$py training/evaluate.py --weights build/runs/sim_c64_equidiff/ema.safetensors --data "$data" --max_scenes 40 \
  --sampler ddim --ddim_steps 10 --compare build/cross_check_cpp.json | tail -1 > build/cross_check.txt
fi
if [ "$part" = shipped ]; then
  $py training/tools/sim_tables.py "$out" "$scenes" --shipped   # the rows to copy into docs/results/sim_test.md
  exit 0
fi
$py training/tools/sim_tables.py "$out" "$scenes"
