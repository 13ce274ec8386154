#!/usr/bin/env bash
# What an idle compute thread's wait for company (--max_queue_delay_ms) buys under load (a
# separate command, not a test): closed-loop throughput and latency with 32 and 4 calls in flight,
# DDPM-200, 20 samples, on the test scenes, for each delay value, REPEAT times (default 2),
# alternating the values so each pair shares the machine's moment. Writes BUILD/bench/queue_delay.md.
# usage: bench/queue_delay_bench.sh [weights] [dataset]   (env: BUILD=build REPEAT=2 DELAYS="2 0" SECONDS_EACH=12)
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-model/weights/equidiff-us101.safetensors}
data=${2:-build/datasets/us101t-test.safetensors}
build=${BUILD:-build}
repeat=${REPEAT:-2}
read -r -a delays <<<"${DELAYS:-2 0}"
each=${SECONDS_EACH:-12}
out=$build/bench/queue_delay
mkdir -p "$out"
rm -f "$out"/*.json
[ -f "$data" ] || { echo "no $data: run scripts/protocol_datasets.sh first" >&2; exit 1; }
cmake --build "$build" -j2 --target equidiff_server equidiff_client >/dev/null
source bench/lib.sh
port=50584
trap 'kill ${srv:-} 2>/dev/null || true' EXIT
for r in $(seq 1 "$repeat"); do
  for d in "${delays[@]}"; do
    for c in 32 4; do
      echo "run $r/$repeat, --max_queue_delay_ms $d, $c in flight..." >&2
      start_server "$build" $port --weights "$weights" --metrics_address "" --log_level warn --max_queue_size 1024 \
        --max_queue_delay_ms "$d" >/dev/null
      "./$build/client/equidiff_client" load --address 127.0.0.1:$port --data "$data" --max_scenes 200 --samples 20 \
        --concurrency "$c" --duration "$each" --warmup 3 --json_out "$out/d${d}_c${c}_r$r.json" >/dev/null
      kill $srv
      wait $srv || true
    done
  done
done
/usr/bin/python3 - "$out" "$repeat" "${delays[@]}" <<'PY'
import json, os, sys
out, repeat, delays = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
lines = [f"Machine: {cpu}, {os.cpu_count()} cores. Closed loop, DDPM-200, 20 samples; each cell lists the {repeat} runs.", "",
         "| `--max_queue_delay_ms` | in flight | requests/s | p50 ms | p99 ms |", "| --- | --- | --- | --- | --- |"]
for d in delays:
    for c in (32, 4):
        runs = [json.load(open(f"{out}/d{d}_c{c}_r{r}.json"))[0] for r in range(1, repeat + 1)]
        col = lambda f: " / ".join(f"{f(x):.1f}" for x in runs)
        lines.append(f"| {d} | {c} | {col(lambda x: x['requests_per_s'])} | {col(lambda x: x['latency_ms']['p50'])} | "
                     f"{col(lambda x: x['latency_ms']['p99'])} |")
open(f"{out}/../queue_delay.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
