#!/usr/bin/env bash
# Denoiser benchmark, all in one run on the same random C = 128, L = 4 weights and batch shapes:
# the C++ engine, ONNX Runtime's CPU build on the exported twin denoiser, the PyTorch twin (as
# written and grouped), and the machine's fp32 GEMM rate. Writes BUILD/bench/denoiser.md.
# usage: bench/run_denoiser_bench.sh [--repeat N] [build-dir]    (or REPEAT=N: the whole comparison
#        N times, each cell the median (min–max) over the runs)
# ONNX Runtime: onnxruntime-node@1.20.1 from npm, installed once into BUILD/ort; without node/npm
# the ORT columns read n/a and the table says why.
set -euo pipefail
cd "$(dirname "$0")/.."
repeat=${REPEAT:-1}
if [[ ${1:-} == --repeat ]]; then
  repeat=$2
  shift 2
fi
build=${1:-build}
py=/usr/bin/python3
out=$build/bench
ort=$build/ort
ort_version=1.20.1
mkdir -p "$out"
cmake --build "$build" --target denoiser_bench -j"$(nproc)" >/dev/null
$py training/tools/make_random_weights.py "$out/bench_weights.safetensors" 128 4

# Sets ort_note to why ONNX Runtime cannot run, or '' when it can.
install_ort() {
  ort_note=""
  if ! command -v node >/dev/null; then
    ort_note="node not found"
    return
  fi
  if ! grep -qs "\"version\": \"$ort_version\"" "$ort/node_modules/onnxruntime-node/package.json"; then
    if ! command -v npm >/dev/null; then
      ort_note="npm not found, and onnxruntime-node@$ort_version is not in $ort"
      return
    fi
    echo "Installing onnxruntime-node@$ort_version into $ort..." >&2
    # --ignore-scripts: the package's install script only fetches GPU providers; the CPU library ships in it.
    if ! npm install --prefix "$ort" --ignore-scripts --no-audit --no-fund "onnxruntime-node@$ort_version" >&2; then
      ort_note="npm install onnxruntime-node@$ort_version failed"
      return
    fi
  fi
  # The native binding can still fail to load (another platform, another libc).
  if ! (cd "$ort" && node -e 'require("onnxruntime-node")') >&2; then
    ort_note="onnxruntime-node@$ort_version is installed in $ort but does not load"
  fi
}
install_ort
if [[ -z $ort_note ]]; then
  echo "Exporting the denoiser to ONNX..." >&2
  $py training/tools/export_onnx.py "$out/bench_weights.safetensors" "$out/onnx" 2>&1 | grep '^{' >&2
else
  echo "WARNING: ONNX Runtime is not measured: $ort_note" >&2
fi

for i in $(seq 1 "$repeat"); do
  run=$out/run$i
  mkdir -p "$run"
  rm -f "$run"/*.jsonl
  echo "Run $i of $repeat: C++ engine... ($(date +%T))" >&2
  "$build/bench/denoiser_bench" "$out/bench_weights.safetensors" | tee "$run/cpp.jsonl" >&2
  if [[ -z $ort_note ]]; then
    echo "Run $i of $repeat: ONNX Runtime... ($(date +%T))" >&2
    # A wrong output fails the whole benchmark (set -e): a fast wrong answer is no comparison.
    node bench/onnx_bench.mjs "$ort" "$out/onnx" | tee "$run/ort.jsonl" >&2
  fi
  echo "Run $i of $repeat: PyTorch twin... ($(date +%T))" >&2
  $py training/tools/bench_twin.py "$out/bench_weights.safetensors" | tee "$run/twin.jsonl" >&2
done
$py bench/denoiser_table.py "$out" "$repeat" "$ort_note"
