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
[ "$part" = shipped ] && exit 0
$py - "$out" "$scenes" <<'PY'
import json, sys
out = sys.argv[1]
ld = lambda n: json.load(open(f"{out}/{n}.json"))
f = lambda v: " | ".join(f"{x:.2f}" for x in v)
eqd = lambda x: x.get("equidiff", x)   # C++ JSON nests the model's metrics; the PyTorch one does not
def rows(name, x):
    e = eqd(x)
    return [f"| {name}, one sample | {f(e['one_sample']['rmse'])} | | | | |",
            f"| {name}, mean of 20 | {f(e['mean_of_samples']['rmse'])} | {e['min_ade']:.2f} | {e['min_fde']:.2f} | "
            f"{e['miss_rate']:.3f} | {e['nll'][4]:.2f} |"]
head = ["| method | RMSE 1 s | 2 s | 3 s | 4 s | 5 s | minADE_20 | minFDE_20 | miss rate | NLL 5 s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
d, r = ld("sim_test_ddpm"), ld("sim_test_ddpm_rotated")
lines = [f"Simulated test set (US-101-like and I-80-like test-seed runs), {d['scenes']} scenes evenly spread, "
         "20 samples each, DDPM-200, the shipped weights.", ""] + head
lines += [f"| CV, last 0.2 s displacement | {f(d['cv_last_displacement']['rmse'])} | | | | |",
          f"| CV, mean velocity over 1 s | {f(d['cv_mean_velocity_1s']['rmse'])} | | | | |"]
lines += rows("EquiDiff (shipped)", d) + rows("EquiDiff (shipped), every scene rotated", r)
diff = max(abs(a - b) for k in ("one_sample", "mean_of_samples") for a, b in
           zip(d["equidiff"][k]["rmse"], r["equidiff"][k]["rmse"]))
lines += ["", f"Rotated test: largest RMSE difference to the unrotated run {diff:.1e} m.", ""]
a = ld("sim_ablation_equidiff")
lines += [f"Ablations: C = D = 64, the same training data (simulated train split), seed and steps; {a['scenes']} "
          "test scenes, 20 samples, DDPM-200, the same scenes and noise for every row.", ""] + head
lines += [f"| CV, last 0.2 s displacement | {f(a['cv_last_displacement']['rmse'])} | | | | |"]
for name, key in (("EquiDiff", "sim_ablation_equidiff"), ("EquiDiff, every scene rotated", "sim_ablation_equidiff_rotated"),
                  ("EquiDiff, the paper's GAT (no edge geometry)", "sim_ablation_equidiff-paper-gat"),
                  ("EquiDiff-Ctx (no GAT)", "sim_ablation_equidiff-ctx"),
                  ("EquiDiff-Eq (no equivariance; PyTorch evaluator)", "sim_ablation_equidiff-eq"),
                  ("EquiDiff-Eq, every scene rotated (PyTorch evaluator)", "sim_ablation_equidiff-eq_rotated")):
    lines += rows(name, ld(key))
import os
n = sys.argv[2]
if os.path.exists(f"{out}/sim_ablation_equidiff_{n}.json"):
    lines += ["", f"The same ablation weights on {n} test scenes (the shipped model's), mean of 20, RMSE 4 s / 5 s, minFDE_20:", ""]
    for name, key in (("EquiDiff", "equidiff"), ("EquiDiff, the paper's GAT", "equidiff-paper-gat"), ("EquiDiff-Ctx", "equidiff-ctx")):
        e = eqd(ld(f"sim_ablation_{key}_{n}"))
        lines.append(f"- {name}: {e['mean_of_samples']['rmse'][3]:.2f} / {e['mean_of_samples']['rmse'][4]:.2f} m, minFDE {e['min_fde']:.2f}")
lines += ["", "Evaluator cross-check (ablation EquiDiff weights, 40 scenes, DDIM-10): PyTorch vs C++ "
          + open("build/cross_check.txt").read().strip().replace("largest difference to the C++ evaluator: ", "largest difference ")]
open(f"{out}/sim_test.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
