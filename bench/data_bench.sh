#!/usr/bin/env bash
# Data pipeline benchmark: read + build (build_dataset) rows per second and peak memory, on the
# real US-101 subset and on one simulated 15-minute US-101-like file (generated here first).
# Writes build/bench/data.md. usage: bench/data_bench.sh [build-dir]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
py=/usr/bin/python3
out=$build/bench
mkdir -p "$out"
cmake --build "$build" --target build_dataset -j"$(nproc)" >/dev/null
ngsim=$([ -f data/real/us101-trajectories-0750am-0805am-subset.txt ] && echo data/real || echo ../shared/data/ngsim)  # scripts/get-data.sh puts the files in data/real/
real=$ngsim/us101-trajectories-0750am-0805am-subset.txt
sim=$out/sim15/us101-test.txt
if [ ! -f "$sim" ]; then
  echo "simulating 15 recorded minutes of the US-101-like site (test seed)..." >&2
  $py data/sumo/generate.py --out "$out/sim15" --sites us101 --splits test --minutes 15
fi
# One Python process per file, so that its children's peak RSS is that file's alone.
measure() {
  $py - "$build/data/build_dataset" "$out" "$@" <<'PY'
import os, resource, subprocess, sys, time
tool, out, path, args = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
best = 1e30
for _ in range(3):
    t0 = time.time()
    r = subprocess.run([tool, "--out", os.path.join(out, "data_bench_out"), "--name", "bench", *args, path],
                       capture_output=True, text=True, check=True)
    best = min(best, time.time() - t0)
info = [l for l in r.stderr.replace("\r", "\n").splitlines() if "vehicles" in l][-1]
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
rows = int(info.split(": ")[1].split(" rows")[0])
samples = int(info.split(" vehicles, ")[1].split(" samples")[0])
print(f"| {os.path.basename(path)} | {os.path.getsize(path) / 1e6:.0f} | {rows} | {samples} | {best:.2f} | "
      f"{rows / best:,.0f} | {peak:.0f} |")
PY
}
cpu=$(grep -m1 "model name" /proc/cpuinfo | cut -d: -f2- | sed 's/^ //')
{
  echo "Machine: $cpu, $(nproc) cores. \`build_dataset\` reads, builds samples and writes the dataset file."
  echo
  echo "| file | size (MB) | rows | samples | seconds (best of 3) | rows per second | peak memory (MB) |"
  echo "| --- | --- | --- | --- | --- | --- | --- |"
  measure "$real"
  measure "$sim" --split test --sample_stride 40
} | tee "$out/data.md"
