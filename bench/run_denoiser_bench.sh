#!/usr/bin/env bash
# Denoiser benchmark: C++ engine vs the PyTorch twin on the same random C = 128, L = 4 weights,
# and vs the machine's fp32 GEMM rate, all in one run. Writes build/bench/denoiser.md.
# usage: bench/run_denoiser_bench.sh [build-dir]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
py=/usr/bin/python3
out=$build/bench
mkdir -p "$out"
cmake --build "$build" --target denoiser_bench -j"$(nproc)" >/dev/null
$py training/tools/make_random_weights.py "$out/bench_weights.safetensors" 128 4
echo "C++ engine..." >&2
"$build/bench/denoiser_bench" "$out/bench_weights.safetensors" | tee "$out/cpp.jsonl" >&2
echo "PyTorch twin..." >&2
$py training/tools/bench_twin.py "$out/bench_weights.safetensors" | tee "$out/twin.jsonl" >&2
$py - "$out" <<'PY'
import json, platform, sys, os
out = sys.argv[1]
cpp = [json.loads(l) for l in open(f"{out}/cpp.jsonl")]
twin = {(r["neighbours"], r["rows"]): r["twin_sample_steps_per_s"] for r in map(json.loads, open(f"{out}/twin.jsonl"))}
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
lines = [f"Machine: {cpu}, {os.cpu_count()} cores. GEMM peak (OpenBLAS sgemm 1536^3): {cpp[0]['gemm_peak_flops']/1e9:.1f} GFLOP/s", "",
         "| neighbours | rows | C++ sample-steps/s | PyTorch twin | C++ / twin | fraction of GEMM peak |", "| --- | --- | --- | --- | --- | --- |"]
for r in cpp[1:]:
    if "rows" not in r:
        continue
    t = twin[(r["neighbours"], r["rows"])]
    lines.append(f"| {r['neighbours']} | {r['rows']} | {r['sample_steps_per_s']:.0f} | {t:.0f} | {r['sample_steps_per_s']/t:.2f} | {r['fraction_of_gemm_peak']:.2f} |")
e2e = cpp[-1]
lines += ["", f"One scene, 20 samples, DDPM-200, 8 neighbours: {e2e['end_to_end_20_samples_ddpm200_ms']:.0f} ms; peak RSS {e2e['peak_rss_mib']:.0f} MiB"]
open(f"{out}/denoiser.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
