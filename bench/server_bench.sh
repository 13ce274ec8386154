#!/usr/bin/env bash
# Server benchmark (a separate command, not a test). On one machine, in one run:
#  1. unloaded latency, one target x 20 samples, DDPM-200 and DDIM-20 (one request in flight);
#  2. saturation throughput (closed loop, 32 in flight: enough to fill both 320-row batches) against the offline engine on the same
#     scenes and batch settings (equidiff_eval, same threads and max rows);
#  3. p50/p90/p99 latency in open loop at about 10 %, 50 % and 90 % of the saturation rate.
# usage: bench/server_bench.sh [weights] [dataset]   -> build/bench/server.md
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-model/weights/equidiff-us101.safetensors}
data=${2:-build/datasets/us101-test.safetensors}
threads=${THREADS:-$(nproc)}
out=build/bench
mkdir -p "$out"
cmake --build build -j"$(nproc)" --target equidiff_server equidiff_client equidiff_eval_tool build_dataset >/dev/null
ngsim=$([ -f data/real/us101-trajectories-0750am-0805am-subset.txt ] && echo data/real || echo ../shared/data/ngsim)  # scripts/get-data.sh puts the files in data/real/
[ -f "$data" ] || ./build/data/build_dataset --out build/datasets --name us101 "$ngsim/us101-trajectories-0750am-0805am-subset.txt"
port=50577
source bench/lib.sh
trap 'kill ${srv:-} 2>/dev/null || true' EXIT
start_server build $port --weights "$weights" --metrics_address "" \
  --compute_threads "$threads" --max_batch_rows 320 --max_queue_size 1024 --log_level warn
C="./build/client/equidiff_client load --address 127.0.0.1:$port --data $data --samples 20 --max_scenes 200"
echo "unloaded latency..." >&2
$C --concurrency 1 --duration 10 --warmup 1 --json_out $out/unloaded_ddpm.json >/dev/null
$C --concurrency 1 --duration 10 --warmup 1 --sampler ddim --ddim_steps 20 --json_out $out/unloaded_ddim.json >/dev/null
echo "saturation..." >&2
$C --concurrency 32 --duration 30 --warmup 5 --json_out $out/saturation.json >/dev/null
echo "offline engine, same scenes and batch settings..." >&2
./build/eval/equidiff_eval --weights "$weights" --data "$data" --max_scenes 200 --samples 20 --threads "$threads" \
  --json $out/offline.json >/dev/null 2>&1
sat=$(/usr/bin/python3 -c "import json;print(json.load(open('$out/saturation.json'))[0]['requests_per_s'])")
for f in 0.1 0.5 0.9; do
  rate=$(/usr/bin/python3 -c "print($sat * $f)")
  echo "open loop at $f x saturation ($rate requests/s)..." >&2
  $C --rate "$rate" --duration 30 --warmup 3 --json_out $out/open_$f.json >/dev/null
done
/usr/bin/python3 - "$out" "$threads" <<'PY'
import json, os, sys
out, threads = sys.argv[1], sys.argv[2]
ld = lambda n: json.load(open(f"{out}/{n}.json"))
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
u1, u2, sat, off = ld("unloaded_ddpm")[0], ld("unloaded_ddim")[0], ld("saturation")[0], ld("offline")
off_samples = off["scenes"] * off["samples_per_scene"] / off["seconds"]
lines = [f"Machine: {cpu}, {os.cpu_count()} cores; server --compute_threads {threads} --max_batch_rows 320.", "",
         "| measurement | value |", "| --- | --- |",
         f"| unloaded latency, 1 target x 20 samples, DDPM-200 (p50 / p99) | {u1['latency_ms']['p50']:.0f} / {u1['latency_ms']['p99']:.0f} ms |",
         f"| unloaded latency, 1 target x 20 samples, DDIM-20 (p50 / p99) | {u2['latency_ms']['p50']:.0f} / {u2['latency_ms']['p99']:.0f} ms |",
         f"| saturation, DDPM-200, 32 in flight | {sat['requests_per_s']:.2f} scenes/s, {sat['samples_per_s']:.0f} samples/s |",
         f"| offline engine, same scenes, {threads} threads | {off['scenes'] / off['seconds']:.2f} scenes/s, {off_samples:.0f} samples/s |",
         f"| server / offline | {sat['samples_per_s'] / off_samples:.2f} |", "",
         "| open-loop load | requests/s | p50 ms | p90 ms | p99 ms | errors |", "| --- | --- | --- | --- | --- | --- |"]
for f in ("0.1", "0.5", "0.9"):
    r = ld(f"open_{f}")[0]
    lines.append(f"| {float(f):.0%} of saturation | {r['requests_per_s']:.2f} | {r['latency_ms']['p50']:.0f} | "
                 f"{r['latency_ms']['p90']:.0f} | {r['latency_ms']['p99']:.0f} | {r['completed'] - r['ok']} |")
open(f"{out}/server.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
