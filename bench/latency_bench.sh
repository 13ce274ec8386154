#!/usr/bin/env bash
# Unloaded end-to-end latency (a separate command, not a test): one call in flight, 1 target x 20
# samples, DDPM-200 and DDIM-20, against a real server on 127.0.0.1, for several server
# configurations in one run, each repeated REPEAT times (default 3). Writes BUILD/bench/latency.md
# with the p50 and p99 of each configuration: the median over the repeats and their range.
# usage: bench/latency_bench.sh [weights] [scene.json]   (env: BUILD=build REPEAT=3 SECONDS_EACH=5)
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-model/weights/equidiff-us101.safetensors}
scene=${2:-examples/scenes/us101-test-0.json}
build=${BUILD:-build}
repeat=${REPEAT:-3}
each=${SECONDS_EACH:-5}
out=$build/bench/latency
mkdir -p "$out"
rm -f "$out"/*.json
cmake --build "$build" -j2 --target equidiff_server equidiff_client >/dev/null
source bench/lib.sh
port=50579
# name|server flags. "defaults" is what the server does with no thread or precision flag.
configs=(
  "defaults (bf16, every CPU)|"
  "fp32, every CPU|--precision fp32"
  "fp32, every CPU, the earlier 2 ms queue delay|--precision fp32 --max_queue_delay_ms 2"
  "fp32, one thread|--precision fp32 --compute_threads 1 --step_threads 1"
  "bf16, one thread|--compute_threads 1 --step_threads 1"
  "int8, every CPU|--precision int8"
)
for r in $(seq 1 "$repeat"); do
  for i in "${!configs[@]}"; do
    IFS='|' read -r name flags <<<"${configs[$i]}"
    # shellcheck disable=SC2086
    start_server "$build" $port --weights "$weights" --metrics_address "" --log_level warn $flags
    for sampler in ddpm ddim; do
      echo "run $r/$repeat, $name, $sampler..." >&2
      "./$build/client/equidiff_client" load --address 127.0.0.1:$port --scene "$scene" --samples 20 --sampler $sampler \
        --ddim_steps 20 --concurrency 1 --duration "$each" --warmup 1 --json_out "$out/c${i}_${sampler}_r$r.json" >/dev/null
    done
    kill $srv
    wait $srv || true
  done
done
/usr/bin/python3 - "$out" "$repeat" "${configs[@]}" <<'PY'
import json, os, statistics, sys
out, repeat, configs = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
flags = next((l.split(":", 1)[1].split() for l in open("/proc/cpuinfo") if l.startswith("flags")), [])
cpu += ", " + ("AVX-512" + (" with BF16" if "avx512_bf16" in flags else "") if "avx512f" in flags else "AVX2, no AVX-512")
def cell(i, s, q):
    v = [json.load(open(f"{out}/c{i}_{s}_r{r}.json"))[0]["latency_ms"][q] for r in range(1, repeat + 1)]
    return f"{statistics.median(v):.1f} ({min(v):.1f}–{max(v):.1f})"
lines = [f"Machine: {cpu}, {os.cpu_count()} cores. One call in flight, 1 target x 20 samples; ms, median (range) of {repeat} runs.", "",
         "| server | DDPM-200 p50 | DDPM-200 p99 | DDIM-20 p50 | DDIM-20 p99 |", "| --- | --- | --- | --- | --- |"]
for i, c in enumerate(configs):
    name, flags = c.split("|")
    label = f"{name} (`{flags}`)" if flags else name
    lines.append(f"| {label} | {cell(i, 'ddpm', 'p50')} | {cell(i, 'ddpm', 'p99')} | {cell(i, 'ddim', 'p50')} | {cell(i, 'ddim', 'p99')} |")
open(f"{out}/../latency.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
