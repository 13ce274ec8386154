#!/usr/bin/env bash
# Saturation with multi-target requests (a separate command, not a test): one real I-80 scene of
# the protocol's test part with TARGETS targets (every agent with a full history, up to TARGETS)
# x 20 samples per call, closed loop with CONCURRENCY calls in flight against a real server on
# 127.0.0.1, with the encoding prefetched off the compute thread (--prefetch_contexts, the default)
# and without it (the encoder on the compute thread when a request starts), for DDIM-20 and
# DDPM-200, alternated REPEAT times. Writes BUILD/bench/multi_target.md: calls/s and samples/s,
# median (min-max) over the repeats, and the median ratio with/without prefetch.
# usage: bench/multi_target_bench.sh   (env: BUILD=build REPEAT=3 SECONDS_EACH=20 TARGETS=16 CONCURRENCY=4)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${BUILD:-build}
repeat=${REPEAT:-3}
each=${SECONDS_EACH:-20}
targets=${TARGETS:-16}
inflight=${CONCURRENCY:-4}
weights=model/weights/equidiff-us101.safetensors
out=$build/bench/multi_target
mkdir -p "$out"
rm -f "$out"/*.json
bash scripts/protocol_datasets.sh >/dev/null
cmake --build "$build" -j2 --target equidiff_server equidiff_client >/dev/null
scene=$out/scene.json
# The client writes the dataset sample as a scene (the call itself goes nowhere: port 1), then
# every agent with a full 3 s history becomes a target.
"./$build/client/equidiff_client" predict --data build/datasets/i80t-test.safetensors --index 2000 --save_scene "$scene.one" \
  --address 127.0.0.1:1 --deadline 1 >/dev/null 2>&1 || true
/usr/bin/python3 - "$scene.one" "$scene" "$targets" <<'PY'
import json, sys
src, dst, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
d = json.load(open(src))
full = [a["id"] for a in d["agents"] if len(a["history"]) == 15]
d["target_ids"] = (d["target_ids"] + [i for i in full if i not in d["target_ids"]])[:n]
d.pop("truth", None)
json.dump(d, open(dst, "w"))
print(f"scene: {len(d['agents'])} agents, {len(d['target_ids'])} targets", file=sys.stderr)
PY
source bench/lib.sh
trap 'kill ${srv:-} 2>/dev/null || true' EXIT
port=50576
for r in $(seq 1 "$repeat"); do
  for prefetch in true false; do
    start_server "$build" $port --weights "$weights" --metrics_address "" --log_level warn --prefetch_contexts=$prefetch
    for sampler in ddim ddpm; do
      echo "run $r/$repeat, prefetch $prefetch, $sampler..." >&2
      "./$build/client/equidiff_client" load --address 127.0.0.1:$port --scene "$scene" --samples 20 --sampler $sampler \
        --ddim_steps 20 --concurrency "$inflight" --duration "$each" --warmup 3 --deadline 120 \
        --json_out "$out/${prefetch}_${sampler}_r$r.json" >/dev/null
    done
    kill $srv
    wait $srv || true
  done
done
/usr/bin/python3 - "$out" "$repeat" "$targets" "$inflight" <<'PY'
import json, os, statistics as st, sys
out, repeat, targets, inflight = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
rate = lambda p, s, r: (lambda j: j["ok"] / j["window_s"])(json.load(open(f"{out}/{p}_{s}_r{r}.json"))[0])
cell = lambda v: f"{st.median(v):.2f} ({min(v):.2f}–{max(v):.2f})"
lines = [f"Machine: {cpu}, {os.cpu_count()} cores; server defaults; {targets} targets x 20 samples per call, "
         f"{inflight} calls in flight; {repeat} runs alternated.", "",
         "| sampler | calls/s, prefetch on | calls/s, prefetch off | samples/s, on | samples/s, off | on / off |",
         "| --- | --- | --- | --- | --- | --- |"]
for s, name in (("ddim", "DDIM-20"), ("ddpm", "DDPM-200")):
    on = [rate("true", s, r) for r in range(1, repeat + 1)]
    off = [rate("false", s, r) for r in range(1, repeat + 1)]
    k = targets * 20
    lines.append(f"| {name} | {cell(on)} | {cell(off)} | {st.median(on) * k:.0f} | {st.median(off) * k:.0f} | "
                 f"{st.median([a / b for a, b in zip(on, off)]):.2f} |")
open(f"{out}/../multi_target.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
