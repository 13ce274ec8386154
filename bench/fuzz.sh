#!/usr/bin/env bash
# Fuzzes the four input parsers with libFuzzer under AddressSanitizer + UndefinedBehaviorSanitizer
# (Debian's clang): the server's request parser, the safetensors loader, the client's scene
# JSON parser and the NGSIM reader (tests/fuzz/). Builds in build-fuzz/ (its own folder), runs
# each harness SECONDS (default 60) from its seed corpus, and prints executions per second,
# coverage and crashes per harness. Exit status 1 if any harness crashed.
#   bash bench/fuzz.sh [SECONDS] [HARNESS ...]     e.g. bash bench/fuzz.sh 600 request_parser
# Crash inputs are kept in build-fuzz/tests/fuzz/crashes/<harness>/; new corpus entries in
# build-fuzz/tests/fuzz/found/<harness>/ (copy interesting ones into tests/fuzz/corpus/).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
harnesses=("$@")
[ ${#harnesses[@]} -gt 0 ] || harnesses=(request_parser safetensors scene_json ngsim_reader)
build=build-fuzz
if ! command -v clang++ >/dev/null; then
  echo "clang++ not found: apt-get install clang libclang-rt-14-dev" >&2
  exit 2
fi
mkdir -p "$build"
CXX=clang++ cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DEQUIDIFF_FUZZ=ON -DEQUIDIFF_SANITIZE=ON \
  -DEQUIDIFF_BUILD_BENCH=OFF >"$build/fuzz-configure.log" 2>&1 || { cat "$build/fuzz-configure.log" >&2; exit 2; }
targets=()
for h in "${harnesses[@]}"; do targets+=("${h}_fuzz"); done
start=$(date +%s)
cmake --build "$build" -j"${JOBS:-2}" --target "${targets[@]}" >"$build/fuzz-build.log" 2>&1 || { tail -30 "$build/fuzz-build.log" >&2; exit 2; }
echo "build: $(( $(date +%s) - start )) s"
printf '%-16s %8s %10s %8s %8s %8s\n' harness seconds execs exec/s cov crashes
failed=0
for h in "${harnesses[@]}"; do
  dir=$build/tests/fuzz
  mkdir -p "$dir/found/$h" "$dir/crashes/$h"
  log=$dir/$h.log
  set +e
  "$dir/${h}_fuzz" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
    -artifact_prefix="$dir/crashes/$h/" "$dir/found/$h" "tests/fuzz/corpus/$h" >"$log" 2>&1
  rc=$?
  set -e
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2)
  crashes=$(find "$dir/crashes/$h" -type f | wc -l)
  printf '%-16s %8s %10s %8s %8s %8s\n' "$h" "$seconds" "${execs:-?}" "${rate:-?}" "${cov:-?}" "$crashes"
  if [ "$rc" -ne 0 ] || [ "$crashes" -gt 0 ]; then
    failed=1
    echo "  $h failed (exit $rc); log: $log" >&2
    grep -m3 -E 'ERROR|runtime error|Abort' "$log" >&2 || true
  fi
done
exit $failed
