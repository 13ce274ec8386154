#!/usr/bin/env bash
# Builds the time-split datasets of the evaluation protocol (docs/evaluation.md) from the two real NGSIM files:
# per file, train = windows ending 30 s before 55 % of the period, val = windows inside [55 %, 70 % - 30 s],
# test = windows starting after 70 % (the last 4.5 min of US-101, the last 3 min of I-80).
# usage: scripts/protocol_datasets.sh [NGSIM_DIR]   (default data/real/ when scripts/get-data.sh has filled it, else ../shared/data/ngsim)
set -euo pipefail
cd "$(dirname "$0")/.."
ngsim=$([ -f data/real/us101-trajectories-0750am-0805am-subset.txt ] && echo data/real || echo ../shared/data/ngsim)  # scripts/get-data.sh puts the files in data/real/
src=${1:-$ngsim}
[ -x build/data/build_dataset ] || { cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null && cmake --build build --target build_dataset -j"$(nproc)"; }
build() {  # NAME FILE
  [ -f "build/datasets/$1-test.safetensors" ] && return 0
  ./build/data/build_dataset --out build/datasets --name "$1" --split time "$src/$2"
}
build us101t us101-trajectories-0750am-0805am-subset.txt
build i80t i80-coifman-li-2017-camera6-0400pm-0410pm.txt
