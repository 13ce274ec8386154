"""The simulated test set's tables (docs/results/sim_test.md) from the evaluators' JSON in OUT.
usage: sim_tables.py OUT SCENES            write OUT/sim_test.md (shipped model, ablations) and print it
       sim_tables.py OUT SCENES --shipped  print only the shipped model's rows (after a new model ships)"""
import json
import os
import sys

HEAD = ["| method | RMSE 1 s | 2 s | 3 s | 4 s | 5 s | minADE_20 | minFDE_20 | miss rate | NLL 5 s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
ABLATIONS = (("EquiDiff", "sim_ablation_equidiff"), ("EquiDiff, every scene rotated", "sim_ablation_equidiff_rotated"),
             ("EquiDiff, the paper's GAT (no edge geometry)", "sim_ablation_equidiff-paper-gat"),
             ("EquiDiff-Ctx (no GAT)", "sim_ablation_equidiff-ctx"),
             ("EquiDiff-Eq (no equivariance; PyTorch evaluator)", "sim_ablation_equidiff-eq"),
             ("EquiDiff-Eq, every scene rotated (PyTorch evaluator)", "sim_ablation_equidiff-eq_rotated"))


def fmt(values):
    return " | ".join(f"{x:.2f}" for x in values)


def model_metrics(result):
    return result.get("equidiff", result)  # C++ JSON nests the model's metrics; the PyTorch one does not


def rows(name, result):
    e = model_metrics(result)
    return [f"| {name}, one sample | {fmt(e['one_sample']['rmse'])} | | | | |",
            f"| {name}, mean of 20 | {fmt(e['mean_of_samples']['rmse'])} | {e['min_ade']:.2f} | {e['min_fde']:.2f} | "
            f"{e['miss_rate']:.3f} | {e['nll'][4]:.2f} |"]


def shipped_section(load):
    d, r = load("sim_test_ddpm"), load("sim_test_ddpm_rotated")
    lines = [f"Simulated test set (US-101-like and I-80-like test-seed runs), {d['scenes']} scenes evenly spread, "
             "20 samples each, DDPM-200, the shipped weights.", ""] + HEAD
    lines += [f"| CV, last 0.2 s displacement | {fmt(d['cv_last_displacement']['rmse'])} | | | | |",
              f"| CV, mean velocity over 1 s | {fmt(d['cv_mean_velocity_1s']['rmse'])} | | | | |"]
    lines += rows("EquiDiff (shipped)", d) + rows("EquiDiff (shipped), every scene rotated", r)
    diff = max(abs(a - b) for k in ("one_sample", "mean_of_samples") for a, b in
               zip(d["equidiff"][k]["rmse"], r["equidiff"][k]["rmse"]))
    return lines + ["", f"Rotated test: largest RMSE difference to the unrotated run {diff:.1e} m.", ""]


def ablation_section(load, out, scenes):
    a = load("sim_ablation_equidiff")
    lines = [f"Ablations: C = D = 64, the same training data (simulated train split), seed and steps; {a['scenes']} "
             "test scenes, 20 samples, DDPM-200, the same scenes and noise for every row.", ""] + HEAD
    lines += [f"| CV, last 0.2 s displacement | {fmt(a['cv_last_displacement']['rmse'])} | | | | |"]
    for name, key in ABLATIONS:
        lines += rows(name, load(key))
    if os.path.exists(f"{out}/sim_ablation_equidiff_{scenes}.json"):
        lines += ["", f"The same ablation weights on {scenes} test scenes (the shipped model's), mean of 20, "
                  "RMSE 4 s / 5 s, minFDE_20:", ""]
        for name, key in (("EquiDiff", "equidiff"), ("EquiDiff, the paper's GAT", "equidiff-paper-gat"),
                          ("EquiDiff-Ctx", "equidiff-ctx")):
            e = model_metrics(load(f"sim_ablation_{key}_{scenes}"))
            lines.append(f"- {name}: {e['mean_of_samples']['rmse'][3]:.2f} / {e['mean_of_samples']['rmse'][4]:.2f} m, "
                         f"minFDE {e['min_fde']:.2f}")
    return lines


def cross_check_line(path="build/cross_check.txt"):
    text = open(path).read().strip().replace("largest difference to the C++ evaluator: ", "largest difference ")
    return ["", "Evaluator cross-check (ablation EquiDiff weights, 40 scenes, DDIM-10): PyTorch vs C++ " + text]


def main(out, scenes, shipped_only):
    def load(name):
        with open(f"{out}/{name}.json") as f:
            return json.load(f)
    lines = shipped_section(load)
    if shipped_only:
        print("\n".join(lines))
        return
    lines += ablation_section(load, out, scenes) + cross_check_line()
    with open(f"{out}/sim_test.md", "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4) or (len(sys.argv) == 4 and sys.argv[3] != "--shipped"):
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2], len(sys.argv) == 4)
