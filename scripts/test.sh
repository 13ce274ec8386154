#!/usr/bin/env bash
# The test command: a Release build with the full suite (C++ tests, the PyTorch twin's tests
# and the parity-fixture regeneration), then an ASan + UBSan build running the C++ suite.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$jobs"
ctest --test-dir build --output-on-failure
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DEQUIDIFF_SANITIZE=ON -DEQUIDIFF_BUILD_BENCH=OFF
cmake --build build-asan -j"$jobs"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-asan --output-on-failure -E "pytorch_twin_tests|parity_fixture_regenerate|parity_test_fresh_fixture"
