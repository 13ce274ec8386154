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
cores = os.cpu_count()
lines = [f"Machine: {cpu}, {cores} cores. GEMM peak (OpenBLAS sgemm 1536^3, all cores): {cpp[0]['gemm_peak_flops']/1e9:.1f} GFLOP/s", "",
         f"| neighbours | rows | C++ 1 thread | C++ {cores} threads | PyTorch twin | C++ {cores} threads / twin | fraction of GEMM peak ({cores} threads) |",
         "| --- | --- | --- | --- | --- | --- | --- |"]
rate = {(r["threads"], r["neighbours"], r["rows"]): r for r in cpp if "rows" in r}
for (th, n, rows), r in sorted(rate.items()):
    if th != 1:
        continue
    m = rate.get((cores, n, rows), r)
    t = twin[(n, rows)]
    lines.append(f"| {n} | {rows} | {r['sample_steps_per_s']:.0f} | {m['sample_steps_per_s']:.0f} | {t:.0f} | "
                 f"{m['sample_steps_per_s']/t:.2f} | {m['fraction_of_gemm_peak']:.2f} |")
e2e = cpp[-1]
lines += ["", f"One scene, 20 samples, DDPM-200, 8 neighbours: {e2e['end_to_end_20_samples_ddpm200_ms']:.0f} ms on one thread, "
          f"{e2e['end_to_end_threads_ms']:.0f} ms on {e2e['threads']}; peak RSS {e2e['peak_rss_mib']:.0f} MiB"]
open(f"{out}/denoiser.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
