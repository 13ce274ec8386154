#!/usr/bin/env bash
# Evaluation tables (docs/results/real_test*, see docs/evaluation.md): the shipped weights on the
# real US-101 subset's test split with the C++ evaluator (DDPM-200, the rotated test, DDIM 10/20/50), written to docs/results/.
# usage: scripts/evaluate.sh [weights] [scenes]
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-model/weights/equidiff-us101.safetensors}
scenes=${2:-1000}
out=docs/results
mkdir -p "$out"
cmake --build build -j"$(nproc)" --target equidiff_eval_tool build_dataset >/dev/null
data=build/datasets/us101-test.safetensors
ngsim=$([ -f data/real/us101-trajectories-0750am-0805am-subset.txt ] && echo data/real || echo ../shared/data/ngsim)  # scripts/get-data.sh puts the files in data/real/
[ -f "$data" ] || ./build/data/build_dataset --out build/datasets --name us101 "$ngsim/us101-trajectories-0750am-0805am-subset.txt"
E="./build/eval/equidiff_eval --weights $weights --data $data --max_scenes $scenes --threads ${EVAL_THREADS:-$(nproc)}"
$E --json $out/real_test_ddpm.json
$E --rotate --json $out/real_test_ddpm_rotated.json
for s in 10 20 50; do $E --sampler ddim --ddim_steps $s --json $out/real_test_ddim$s.json; done
# The PyTorch evaluator on the same weights, scenes and noise (40 scenes, DDIM-10).
./build/eval/equidiff_eval --weights "$weights" --data $data --max_scenes 40 --sampler ddim --ddim_steps 10 \
  --threads 1 --json build/cross_check_real_cpp.json >/dev/null
/usr/bin/python3 training/evaluate.py --weights "$weights" --data $data --max_scenes 40 --sampler ddim --ddim_steps 10 \
  --compare build/cross_check_real_cpp.json 2>/dev/null | tail -1 > build/cross_check_real.txt
/usr/bin/python3 - "$out" "$scenes" <<'PY'
import json, sys
out, scenes = sys.argv[1], sys.argv[2]
ld = lambda n: json.load(open(f"{out}/{n}.json"))
d, r = ld("real_test_ddpm"), ld("real_test_ddpm_rotated")
f = lambda v: " | ".join(f"{x:.2f}" for x in v)
rows = ["| method | RMSE 1 s | 2 s | 3 s | 4 s | 5 s | minADE_20 | minFDE_20 | miss rate | NLL 5 s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        f"| CV, last 0.2 s displacement | {f(d['cv_last_displacement']['rmse'])} | | | | |",
        f"| CV, mean velocity over 1 s | {f(d['cv_mean_velocity_1s']['rmse'])} | | | | |"]
def eq(name, x):
    e = x["equidiff"]
    rows.append(f"| {name}, one sample | {f(e['one_sample']['rmse'])} | | | | |")
    rows.append(f"| {name}, mean of 20 | {f(e['mean_of_samples']['rmse'])} | {e['min_ade']:.2f} | {e['min_fde']:.2f} | "
                f"{e['miss_rate']:.3f} | {e['nll'][4]:.2f} |")
eq("EquiDiff (DDPM-200)", d)
eq("EquiDiff (DDPM-200), every scene rotated", r)
diff = max(abs(a - b) for k in ("one_sample", "mean_of_samples") for a, b in
           zip(d["equidiff"][k]["rmse"], r["equidiff"][k]["rmse"]))
lines = [f"Real US-101 subset, test split, {d['scenes']} scenes evenly spread over the split, 20 samples each.", ""] + rows
lines += ["", f"Rotated test: largest RMSE difference to the unrotated run {diff:.1e} m.", "",
          "| sampler | RMSE 5 s, mean of 20 | RMSE 5 s, one sample | ms per scene (20 samples, one thread) |",
          "| --- | --- | --- | --- |"]
for name, key in (("DDPM-200", "real_test_ddpm"), ("DDIM-50", "real_test_ddim50"), ("DDIM-20", "real_test_ddim20"),
                  ("DDIM-10", "real_test_ddim10")):
    x = ld(key)
    lines.append(f"| {name} | {x['equidiff']['mean_of_samples']['rmse'][4]:.2f} | {x['equidiff']['one_sample']['rmse'][4]:.2f} | "
                 f"{x['ms_per_scene_per_thread']:.0f} |")
lines += ["", "Evaluator cross-check (these weights, 40 scenes, DDIM-10): PyTorch vs C++ "
          + open("build/cross_check_real.txt").read().strip().replace("largest difference to the C++ evaluator: ", "largest difference ")]
open(f"{out}/real_test.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
