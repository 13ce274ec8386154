#!/usr/bin/env bash
# Regenerates the simulated NGSIM-like data from its seeds (data/sumo/) and builds its datasets:
# two sites (US-101-like, I-80-like) x three runs (train, val, test seeds), each run 3 minutes of
# warm-up + 45 recorded minutes at 0.1 s, then build/datasets/sim-{train,val,test}.safetensors.
# Runs go in parallel, one per core. usage: scripts/simulate.sh [RECORDED_MINUTES]
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-45}
py=/usr/bin/python3
command -v sumo >/dev/null || { echo "sumo is missing: run scripts/install-deps.sh" >&2; exit 1; }
[ -x build/data/build_dataset ] || { cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null && cmake --build build --target build_dataset -j"$(nproc)"; }
# One process per (site, split) run, as many at a time as there are cores.
printf '%s\n' us101:train us101:val us101:test i80:train i80:val i80:test |
  xargs -P "$(nproc)" -I{} sh -c 'site=${1%%:*}; split=${1##*:};
    '"$py"' data/sumo/generate.py --out "build/sim/$site-$split" --sites "$site" --splits "$split" --minutes '"$minutes" _ {}
# Every vehicle is present in simulated traffic, so one sample per vehicle every 4 s (not 0.2 s)
# keeps the files to a few hundred MB; a split is a whole simulation run (its own seed).
for split in train val test; do
  ./build/data/build_dataset --out build/datasets --name sim --split "$split" --sample_stride 40 \
    "build/sim/us101-$split/us101-$split.txt" "build/sim/i80-$split/i80-$split.txt"
done
